"""The Robotiq 2F-85 gripper: its register map and a Modbus driver."""

from rotipbot.hardware.robotiq.gripper import (
    GripperError,
    RobotiqConfig,
    RobotiqGripper,
)
from rotipbot.hardware.robotiq.registers import Calibration, Command, Status

__all__ = ["Calibration", "Command", "GripperError", "RobotiqConfig", "RobotiqGripper", "Status"]
