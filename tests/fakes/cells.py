"""Cell-file pieces the hardware tests share."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rotipbot.hardware.rig import RigCalibration


def save_plain_rig(folder: Path) -> Path:
    """A rig.json with every mount at the end effector: for tests that never look through it."""
    return RigCalibration(
        T_E_camera=np.eye(4),
        finger_spacing=0.04,
        T_E_finger={"active": np.eye(4), "passive": np.eye(4)},
        marker_length=0.0225,
        T_M_T=np.eye(4),
    ).save(folder / "rig.json")
