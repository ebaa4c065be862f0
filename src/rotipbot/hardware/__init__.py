"""Hardware abstraction: the interfaces every simulated or real device implements."""

from rotipbot.hardware.interfaces import (
    Arm,
    ArmState,
    Device,
    DeviceNotConnectedError,
    Gripper,
    GripperState,
    ProtectiveStopError,
    RGBDCamera,
    RGBDFrame,
    TactileReading,
    TactileSensor,
    TipMotor,
    TipMotorState,
    WrenchSensor,
)

__all__ = [
    "Arm", "ArmState", "Device", "DeviceNotConnectedError", "Gripper", "GripperState", "ProtectiveStopError",
    "RGBDCamera", "RGBDFrame", "TactileReading", "TactileSensor", "TipMotor", "TipMotorState", "WrenchSensor",
]
