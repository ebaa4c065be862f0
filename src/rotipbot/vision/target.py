"""The vision-guided target pose chain (paper Eq. 1)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotipbot.geometry import se3
from rotipbot.geometry.checks import transform


def target_pose(
    T_W_E: ArrayLike, T_E_C: ArrayLike, T_C_M: ArrayLike, T_M_T: ArrayLike
) -> NDArray[np.float64]:
    """T_W^T = T_W^E T_E^C T_C^M T_M^T: end-effector, camera mount, marker pose, grasp offset."""
    named = {"T_W_E": T_W_E, "T_E_C": T_E_C, "T_C_M": T_C_M, "T_M_T": T_M_T}
    return se3.compose(*(transform(T, name) for name, T in named.items()))
