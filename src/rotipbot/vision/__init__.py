"""Vision: marker pose and the chain to the grasp target."""

from rotipbot.vision.target import target_pose

__all__ = ["target_pose"]
