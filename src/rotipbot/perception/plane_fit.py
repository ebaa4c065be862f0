"""Robust plane fitting: vectorised RANSAC, then least squares on the inliers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotipbot.exceptions import PlaneFitError
from rotipbot.geometry.checks import finite_array


@dataclass(frozen=True)
class Plane:
    """n . x = n . point, with ``inliers`` marking the points that support it."""

    normal: NDArray[np.float64]
    point: NDArray[np.float64]
    inliers: NDArray[np.bool_]
    rms: float

    @property
    def inlier_ratio(self) -> float:
        return float(self.inliers.mean())


def fit_plane_lstsq(points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Total least squares plane (normal, centroid) through >= 3 points: the smallest singular vector."""
    p = finite_array(points, "points", (None, 3))
    if len(p) < 3:
        raise PlaneFitError(f"need at least 3 points for a plane, got {len(p)}")
    c = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - c, full_matrices=False)
    if s[1] < 1e-12 * max(s[0], 1e-300):
        raise PlaneFitError("points are collinear: the plane is undetermined")
    return vt[2], c


def fit_plane_ransac(
    points: ArrayLike,
    threshold: float,
    rng: np.random.Generator,
    iterations: int = 256,
    min_inliers: int = 8,
) -> Plane:
    """RANSAC (MSAC scoring) over ``iterations`` random triples at once, refined by least squares on the inliers.

    All hypotheses are scored in one matrix product, which keeps this at a fraction of a
    millisecond for the ~1000 boundary points of a contact.
    """
    p = finite_array(points, "points", (None, 3))
    n = len(p)
    if n < max(3, min_inliers):
        raise PlaneFitError(f"need at least {max(3, min_inliers)} points for a robust plane, got {n}")
    idx = (
        np.stack([rng.choice(n, size=3, replace=False) for _ in range(iterations)])
        if n < 16
        else rng.integers(0, n, size=(iterations, 3))
    )
    a, b, c = p[idx[:, 0]], p[idx[:, 1]], p[idx[:, 2]]
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    good = norms > 1e-15
    if not np.any(good):
        raise PlaneFitError("all sampled triples were degenerate (points collinear or repeated)")
    normals, a = normals[good] / norms[good, None], a[good]
    dist = np.abs(p @ normals.T - np.einsum("ij,ij->i", a, normals))  # (n, hypotheses)
    cost = np.minimum(dist, threshold).__pow__(2).sum(axis=0)  # MSAC: inliers scored by residual
    inliers = dist[:, int(np.argmin(cost))] < threshold
    for _ in range(2):  # refit, then re-select inliers against the refined plane
        if inliers.sum() < min_inliers:
            raise PlaneFitError(
                f"only {int(inliers.sum())} of {n} points agree on a plane (need {min_inliers})"
            )
        normal, centroid = fit_plane_lstsq(p[inliers])
        inliers = np.abs((p - centroid) @ normal) < threshold
    normal, centroid = fit_plane_lstsq(p[inliers])
    rms = float(np.sqrt(np.mean(((p[inliers] - centroid) @ normal) ** 2)))
    return Plane(normal=normal, point=centroid, inliers=inliers, rms=rms)
