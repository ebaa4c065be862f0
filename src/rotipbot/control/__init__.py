"""Control: pose error, tactile pose adjustment and continuous adjustment."""

from rotipbot.control.adjustment import (
    ContinuousAdjustment,
    align_reference_to_contact,
    continuous_adjustment,
)
from rotipbot.geometry.se3 import pose_error

__all__ = ["ContinuousAdjustment", "align_reference_to_contact", "continuous_adjustment", "pose_error"]
