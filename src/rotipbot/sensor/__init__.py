"""The RoTip sensor: camera-membrane geometry, calibration files, mounting and calibration."""

from rotipbot.sensor.calibration import (
    DEFAULT_SENSOR,
    load_calibration,
    save_calibration,
    shipped_sensors,
)
from rotipbot.sensor.model import Backprojection, Intrinsics, Membrane, RoTipModel
from rotipbot.sensor.mount import FingerMount

__all__ = [
    "DEFAULT_SENSOR",
    "Backprojection",
    "FingerMount",
    "Intrinsics",
    "Membrane",
    "RoTipModel",
    "load_calibration",
    "save_calibration",
    "shipped_sensors",
]
