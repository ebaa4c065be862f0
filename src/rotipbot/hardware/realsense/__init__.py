"""Driver for the wrist RGB-D camera (Intel RealSense D435)."""

from rotipbot.hardware.realsense.camera import (
    RealSenseCamera,
    RealSenseConfig,
    RealSenseError,
    write_recording,
)

__all__ = ["RealSenseCamera", "RealSenseConfig", "RealSenseError", "write_recording"]
