"""Rotations the paper writes down: Rodrigues alignment of one direction onto another."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from rotipbot.geometry.checks import unit_vector

_PARALLEL_TOL = 1e-9


def rotation_about(axis: str, angle_rad: float) -> NDArray[np.float64]:
    """Elementary rotation about 'x', 'y' or 'z'."""
    return np.asarray(Rotation.from_euler(axis, angle_rad).as_matrix(), np.float64)


def align(n1: ArrayLike, n2: ArrayLike) -> NDArray[np.float64]:
    """R with R n1 = n2 by the shortest rotation (Rodrigues, paper Sec. IV-B).

    The paper's formula R = I + sin(t) A + (1 - cos(t)) A^2 holds for A built from the
    *normalised* axis n1 x n2; scipy's rotation vector is exactly that formula. When n1 and
    n2 are parallel the axis is undefined: identity for the same direction, and a half turn
    about any axis perpendicular to n1 for opposite directions.
    """
    a = unit_vector(n1, "n1")
    b = unit_vector(n2, "n2")
    axis = np.cross(a, b)
    s = np.linalg.norm(axis)
    c = float(np.clip(a @ b, -1.0, 1.0))
    if s < _PARALLEL_TOL:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, np.eye(3)[np.argmin(np.abs(a))])
        return np.asarray(Rotation.from_rotvec(np.pi * perp / np.linalg.norm(perp)).as_matrix(), np.float64)
    theta = np.arctan2(s, c)
    return np.asarray(Rotation.from_rotvec(theta * axis / s).as_matrix(), np.float64)


def angle_between(a: ArrayLike, b: ArrayLike) -> float:
    """Angle in radians between two directions (paper Eq. for e_n), robust near 0 and pi."""
    u = unit_vector(a, "a")
    v = unit_vector(b, "b")
    return float(np.arctan2(np.linalg.norm(np.cross(u, v)), u @ v))
