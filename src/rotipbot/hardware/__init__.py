"""Hardware abstraction: the interfaces every simulated or real device implements."""

from rotipbot.hardware.interfaces import (
    Arm,
    ArmState,
    Clock,
    Device,
    DeviceNotConnectedError,
    Gripper,
    GripperState,
    ProtectiveStopError,
    RGBDCamera,
    RGBDFrame,
    TactileFrame,
    TactileSensor,
    TipMotor,
    TipMotorState,
    WallClock,
    WrenchSensor,
)
from rotipbot.hardware.rig import Rig, RigCalibration, load_rig_calibration

__all__ = [
    "Arm",
    "ArmState",
    "Clock",
    "Rig",
    "RigCalibration",
    "WallClock",
    "load_rig_calibration",
    "Device",
    "DeviceNotConnectedError",
    "Gripper",
    "GripperState",
    "ProtectiveStopError",
    "RGBDCamera",
    "RGBDFrame",
    "TactileFrame",
    "TactileSensor",
    "TipMotor",
    "TipMotorState",
    "WrenchSensor",
]
