"""Drivers for the RoTip fingertips: the camera inside each membrane."""

from rotipbot.hardware.rotip.camera import RoTipCamera, RoTipCameraConfig

__all__ = ["RoTipCamera", "RoTipCameraConfig"]
