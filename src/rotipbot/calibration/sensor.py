"""Sensor calibration (paper Appendix D): camera intrinsics, then membrane offsets (ox, oy, oz).

Intrinsics come from checkerboard views (OpenCV). The offsets are found by least squares
over two kinds of contact masks: vertical presses, whose contact must be centred on the
tip's axis, and presses tilted by known angles (+-45 deg), whose fitted plane must match
the known plane. Residuals are scaled to 0.1 mm and 1 deg so neither kind dominates.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from rotipbot.exceptions import CalibrationDataError
from rotipbot.geometry.checks import unit_vector
from rotipbot.perception.contact_plane import (
    boundary_pixels,
    check_mask,
    estimate_contact_plane,
)
from rotipbot.perception.plane_fit import fit_plane_lstsq
from rotipbot.sensor.model import Intrinsics, RoTipModel
from rotipbot.sensor.synthetic import CHECKER_PATTERN

_CENTRE_SCALE = 1e-4  # m
_ANGLE_SCALE = np.radians(1.0)


@dataclass(frozen=True)
class IntrinsicsResult:
    intrinsics: Intrinsics
    rms_px: float
    views_used: int
    views_rejected: int


def calibrate_intrinsics(
    images: Sequence[NDArray[np.uint8]],
    pattern: tuple[int, int] = CHECKER_PATTERN,
    square: float = 0.003,
    min_views: int = 3,
) -> IntrinsicsResult:
    """Pinhole intrinsics + distortion from grayscale or BGR checkerboard images."""
    if not images:
        raise CalibrationDataError("no checkerboard images given")
    size = images[0].shape[1], images[0].shape[0]
    objp = np.zeros((pattern[0] * pattern[1], 3), np.float32)
    objp[:, :2] = np.mgrid[0 : pattern[0], 0 : pattern[1]].T.reshape(-1, 2) * square
    obj_pts, img_pts = [], []
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    for i, img in enumerate(images):
        gray = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        if (gray.shape[1], gray.shape[0]) != size:
            raise CalibrationDataError(
                f"image {i} is {gray.shape[1]}x{gray.shape[0]}, expected {size[0]}x{size[1]}"
            )
        found, corners = cv2.findChessboardCorners(
            gray, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH + cv2.CALIB_CB_NORMALIZE_IMAGE
        )
        if not found:
            continue
        obj_pts.append(objp)
        img_pts.append(cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), criteria))
    if len(obj_pts) < min_views:
        raise CalibrationDataError(
            f"checkerboard ({pattern[0]}x{pattern[1]} inner corners) found in {len(obj_pts)} of {len(images)} images; need {min_views}"
        )
    rms, K, dist, _, _ = cv2.calibrateCamera(obj_pts, img_pts, size, None, None)
    intr = Intrinsics(
        fx=float(K[0, 0]),
        fy=float(K[1, 1]),
        cx=float(K[0, 2]),
        cy=float(K[1, 2]),
        width=size[0],
        height=size[1],
        distortion=tuple(float(d) for d in dist.ravel()[:5]),
    )
    return IntrinsicsResult(intr, float(rms), len(obj_pts), len(images) - len(obj_pts))


@dataclass(frozen=True)
class OffsetsResult:
    model: RoTipModel
    initial_offset: tuple[float, float, float]
    centre_errors_mm: list[float]  # per vertical mask, after calibration
    normal_errors_deg: list[float]  # per tilted mask, after calibration
    initial_centre_errors_mm: list[float]
    initial_normal_errors_deg: list[float]


def _contact_centre(model: RoTipModel, contour_px: NDArray[np.float64]) -> NDArray[np.float64]:
    """Arc-length weighted centroid of the back-projected closed contour: unbiased by pixel density."""
    p = model.backproject(contour_px).points
    q = np.roll(p, -1, axis=0)
    seg = np.linalg.norm(q - p, axis=1)
    return ((p + q) / 2 * seg[:, None]).sum(axis=0) / seg.sum()


def _oriented_normal(model: RoTipModel, px: NDArray[np.float64]) -> NDArray[np.float64]:
    pts = model.backproject(px).points
    n, c = fit_plane_lstsq(pts)
    return n if n @ (model.membrane.centre - c) > 0 else -n


def _errors(
    model: RoTipModel,
    vertical: list[NDArray[np.float64]],
    tilted: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Residuals: contact centre vs tip axis (m, xy), fitted vs known normal (unit-vector difference)."""
    o = model.membrane.centre
    centre = [(_contact_centre(model, c) - o)[:2] for c in vertical]
    normal = [_oriented_normal(model, px) - n for px, n in tilted]
    return np.array(centre).reshape(-1, 2), np.array(normal).reshape(-1, 3)


MAX_PLANE_ERROR_DEG = 10.0  # a calibrated sensor recovers a known press to a degree or two
MAX_CENTRE_ERROR_MM = 1.0


def calibrate_offsets(
    model: RoTipModel,
    vertical_masks: Sequence[ArrayLike],
    tilted_masks: Sequence[tuple[ArrayLike, ArrayLike]],
) -> OffsetsResult:
    """Refine (ox, oy, oz) of ``model`` from vertical and tilted (mask, known normal in C) presses.

    Boundary pixels are fixed once (tilted ones to the RANSAC inliers at the initial guess)
    so the objective is smooth in the offsets.
    """
    if not vertical_masks:
        raise CalibrationDataError("offset calibration needs at least one vertical contact mask (for ox, oy)")
    if len(tilted_masks) < 2:
        raise CalibrationDataError(
            "offset calibration needs at least two tilted contact masks (for oz), e.g. +45 and -45 deg"
        )
    vertical = [
        boundary_pixels(check_mask(m, model), max_points=10**9) for m in vertical_masks
    ]  # in contour order
    tilted = []
    for mask, normal in tilted_masks:
        cp = estimate_contact_plane(mask, model)
        tilted.append((cp.boundary_px[cp.plane.inliers], unit_vector(normal, "known normal")))

    def residuals(o: NDArray[np.float64]) -> NDArray[np.float64]:
        ce, ne = _errors(model.with_offset(o), vertical, tilted)
        return np.concatenate([ce.ravel() / _CENTRE_SCALE, ne.ravel() / _ANGLE_SCALE])

    o0 = model.membrane.centre
    r = model.membrane.radius
    lower = [-0.5 * r, -0.5 * r, 0.25 * o0[2]]
    upper = [0.5 * r, 0.5 * r, 4.0 * o0[2]]
    sol = least_squares(
        residuals, np.clip(o0, lower, upper), bounds=(lower, upper), x_scale=1e-3, diff_step=1e-4
    )
    calibrated = model.with_offset(sol.x)

    def report(m: RoTipModel) -> tuple[list[float], list[float]]:
        ce, ne = _errors(m, vertical, tilted)
        ang = [float(np.degrees(2 * np.arcsin(np.clip(np.linalg.norm(d) / 2, 0, 1)))) for d in ne]
        return [float(np.linalg.norm(c) * 1e3) for c in ce], ang

    ce1, ne1 = report(calibrated)
    ce0, ne0 = report(model)
    if max(ne1) > MAX_PLANE_ERROR_DEG or max(ce1) > MAX_CENTRE_ERROR_MM:
        raise CalibrationDataError(
            f"offset calibration does not explain the presses: tilted-plane errors up to {max(ne1):.1f} deg "
            f"(at most {MAX_PLANE_ERROR_DEG} deg), vertical centres up to {max(ce1):.2f} mm (at most "
            f"{MAX_CENTRE_ERROR_MM} mm); check that each known normal points out of the surface, towards the sensor"
        )
    if np.any(np.isclose(sol.x, lower, rtol=0, atol=1e-6)) or np.any(
        np.isclose(sol.x, upper, rtol=0, atol=1e-6)
    ):
        raise CalibrationDataError(
            f"offset calibration ended on a bound of its search ({np.round(sol.x * 1e3, 3).tolist()} mm): the data do not fix the offsets"
        )
    return OffsetsResult(calibrated, tuple(float(v) for v in o0), ce1, ne1, ce0, ne0)  # type: ignore[arg-type]


def read_mask(path: Path) -> NDArray[np.bool_]:
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise CalibrationDataError(f"cannot read mask image '{path}'")
    return img > 127


def load_offset_data(
    manifest: str | os.PathLike[str],
) -> tuple[list[NDArray[np.bool_]], list[tuple[NDArray[np.bool_], NDArray[np.float64]]]]:
    """Read an offsets manifest: ``{"vertical": [png, ...], "tilted": [{"mask": png, "normal": [x, y, z]}, ...]}``.

    Paths are relative to the manifest; normals are the known surface normals in the camera
    frame, pointing out of the surface towards the sensor. Masks: non-zero = contact.
    """
    path = Path(manifest)
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:  # ValueError: bad JSON or not UTF-8
        raise CalibrationDataError(f"cannot read offsets manifest '{path}': {exc}") from exc
    if (
        not isinstance(doc, dict)
        or not isinstance(doc.get("vertical"), list)
        or not isinstance(doc.get("tilted"), list)
    ):
        raise CalibrationDataError(f"{path}: manifest needs lists 'vertical' and 'tilted'")
    try:
        vertical = [read_mask(path.parent / v) for v in doc["vertical"]]
        tilted = [
            (read_mask(path.parent / t["mask"]), unit_vector(t["normal"], f"normal of {t['mask']}"))
            for t in doc["tilted"]
        ]
    except (KeyError, TypeError) as exc:
        raise CalibrationDataError(f"{path}: each tilted entry needs 'mask' and 'normal' ({exc})") from exc
    return vertical, tilted


__all__ = [
    "IntrinsicsResult",
    "OffsetsResult",
    "calibrate_intrinsics",
    "calibrate_offsets",
    "load_offset_data",
    "read_mask",
]
