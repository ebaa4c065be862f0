"""The RoTip tip motors on a Dynamixel Protocol 2.0 bus."""

from rotipbot.hardware.dynamixel.motor import (
    DynamixelBus,
    DynamixelConfig,
    DynamixelTipMotor,
    MotorError,
    MotorModel,
)

__all__ = ["DynamixelBus", "DynamixelConfig", "DynamixelTipMotor", "MotorError", "MotorModel"]
