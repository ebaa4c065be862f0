"""Input validation shared by every geometric function: fail loudly and by name."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotipbot.exceptions import InvalidInputError, InvalidPoseError

_ORTHO_TOL = 1e-6


def finite_array(x: ArrayLike, name: str, shape: tuple[int | None, ...] | None = None) -> NDArray[np.float64]:
    """Return ``x`` as a float64 array, checking finiteness and (optionally) shape; ``None`` = any size."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be numeric, got {type(x).__name__}") from exc
    if shape is not None:
        ok = a.ndim == len(shape) and all(s is None or s == d for s, d in zip(shape, a.shape))
        if not ok:
            want = "x".join("N" if s is None else str(s) for s in shape)
            raise InvalidInputError(f"{name} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidInputError(f"{name} contains NaN or inf")
    return a


def unit_vector(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """A finite, non-zero 3-vector, normalised."""
    v = finite_array(x, name, (3,))
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise InvalidInputError(f"{name} must be non-zero")
    return v / n


def rotation_matrix(R: ArrayLike, name: str = "rotation") -> NDArray[np.float64]:
    """A 3x3 proper orthonormal matrix."""
    M = finite_array(R, name, (3, 3))
    if not np.allclose(M.T @ M, np.eye(3), atol=_ORTHO_TOL) or np.linalg.det(M) < 0:
        raise InvalidPoseError(f"{name} is not a proper rotation matrix (R^T R != I or det < 0)")
    return M


def transform(T: ArrayLike, name: str = "transform") -> NDArray[np.float64]:
    """A 4x4 homogeneous rigid transform."""
    try:
        M = finite_array(T, name, (4, 4))
    except InvalidInputError as exc:
        raise InvalidPoseError(str(exc)) from exc
    rotation_matrix(M[:3, :3], f"{name}[:3, :3]")
    if not np.allclose(M[3], [0.0, 0.0, 0.0, 1.0], atol=_ORTHO_TOL):
        raise InvalidPoseError(f"{name} last row must be [0, 0, 0, 1], got {M[3].tolist()}")
    return M
