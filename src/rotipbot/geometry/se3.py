"""SE(3) exponential/logarithm and the paper's pose error e_T = log(T^-1 T_ref)^vee.

Twists are ordered (v, w): translation first, because Algorithm 1 thresholds ``e_T[0:3]``
as the translational part. The maps themselves come from pytransform3d (which orders
(w, v)); this module only fixes the convention and validates input.
"""

from __future__ import annotations

import numpy as np
import pytransform3d.transformations as pt
from numpy.typing import ArrayLike, NDArray

from rotipbot.geometry.checks import finite_array, rotation_matrix, transform


def make(R: ArrayLike | None = None, p: ArrayLike | None = None) -> NDArray[np.float64]:
    """Homogeneous transform from a rotation matrix and a translation (either may be omitted)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = rotation_matrix(R)
    if p is not None:
        T[:3, 3] = finite_array(p, "translation", (3,))
    return T


def inverse(T: ArrayLike) -> NDArray[np.float64]:
    """Closed-form inverse of a rigid transform."""
    M = transform(T)
    R, p = M[:3, :3], M[:3, 3]
    return make(R.T, -R.T @ p)


def compose(*Ts: ArrayLike) -> NDArray[np.float64]:
    """Left-to-right product T1 T2 ... Tn of validated rigid transforms."""
    out = np.eye(4)
    for i, T in enumerate(Ts):
        out = out @ transform(T, f"transform #{i}")
    return out


def exp(xi: ArrayLike) -> NDArray[np.float64]:
    """exp(xi^) for a twist xi = (v, w) in R^6."""
    x = finite_array(xi, "twist", (6,))
    return pt.transform_from_exponential_coordinates(np.concatenate([x[3:], x[:3]]))


def log(T: ArrayLike) -> NDArray[np.float64]:
    """log(T)^vee = (v, w), with ||w|| in [0, pi]."""
    M = transform(T)
    Stheta = pt.exponential_coordinates_from_transform(M)
    return np.concatenate([Stheta[3:], Stheta[:3]])


def pose_error(T: ArrayLike, T_ref: ArrayLike) -> NDArray[np.float64]:
    """e_T = log(T^-1 T_ref)^vee: the twist, in the current frame, that carries T onto T_ref."""
    return log(inverse(T) @ transform(T_ref, "T_ref"))
