"""Rigid-body math: SE(3) maps (pytransform3d) and rotations (scipy), validated."""

from rotipbot.geometry import se3
from rotipbot.geometry.rotations import align, angle_between, rotation_about

__all__ = ["align", "angle_between", "rotation_about", "se3"]
