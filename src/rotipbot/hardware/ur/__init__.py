"""The UR5e arm and its wrist F/T through ur-rtde."""

from rotipbot.hardware.ur.arm import (
    ArmError,
    URArm,
    URConfig,
    URWrench,
    matrix_to_pose,
    pose_to_matrix,
    unlock_protective_stop,
)

__all__ = [
    "ArmError",
    "URArm",
    "URConfig",
    "URWrench",
    "matrix_to_pose",
    "pose_to_matrix",
    "unlock_protective_stop",
]
