"""Contact masks and calibration images computed from the sensor geometry.

These stand in for real RoTip data wherever the ground truth must be known exactly:
benchmarks, calibration tests and the `rotipbot calibrate synthetic` example set.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotipbot._atomic import write_json
from rotipbot.geometry import rotation_about, se3
from rotipbot.geometry.checks import finite_array, unit_vector
from rotipbot.sensor.calibration import save_calibration
from rotipbot.sensor.model import RoTipModel, membrane_map

CHECKER_PATTERN = (7, 8)  # inner corners, as in the paper's Appendix D


def plane_press_mask(model: RoTipModel, normal_C: ArrayLike, depth: float) -> NDArray[np.bool_]:
    """Pixels whose membrane point lies behind a flat surface pressed ``depth`` metres in.

    ``normal_C`` is the surface normal in the camera frame, pointing out of the surface
    towards the sensor; the surface touches the membrane's most exposed point and is then
    advanced by ``depth``. The boundary of this mask lies exactly on the plane.
    """
    n = unit_vector(normal_C, "normal_C")
    d = float(finite_array(depth, "depth"))
    pts, valid = membrane_map(model)
    signed = (pts - model.membrane.centre) @ n  # NaN where invalid
    with np.errstate(invalid="ignore"):
        return valid & (signed < -(model.membrane.radius - d))


@dataclass(frozen=True)
class MaskImperfections:
    """What makes a segmented contact mask differ from the geometric truth."""

    jitter_px: float = 2.5  # amplitude of a smooth boundary displacement field
    max_blobs: int = 3  # spurious false-positive blobs, 0..max_blobs per mask
    blob_radius_px: tuple[float, float] = (4.0, 14.0)
    occlusion: tuple[float, float] = (0.0, 0.2)  # fraction of the contact cut away by a straight edge


def perturb_mask(
    mask: NDArray[np.bool_], rng: np.random.Generator, imp: MaskImperfections = MaskImperfections()
) -> NDArray[np.bool_]:
    """A realistic segmentation of ``mask``: jittered boundary, spurious blobs, partial occlusion."""
    h, w = mask.shape
    out: NDArray[np.uint8] = mask.astype(np.uint8)
    if imp.jitter_px > 0:
        coarse = rng.normal(0.0, imp.jitter_px / 2.0, size=(2, 7, 9)).astype(np.float32)
        dx = cv2.resize(coarse[0], (w, h), interpolation=cv2.INTER_CUBIC)
        dy = cv2.resize(coarse[1], (w, h), interpolation=cv2.INTER_CUBIC)
        gx, gy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        out = np.asarray(
            cv2.remap(
                out, gx + dx, gy + dy, interpolation=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE
            ),
            np.uint8,
        )
    lo, hi = imp.occlusion
    frac = rng.uniform(lo, hi)
    ys, xs = np.nonzero(out)
    if frac > 0 and len(xs) > 0:
        direction = rng.normal(size=2)
        proj = xs * direction[0] + ys * direction[1]
        cut = proj > np.quantile(proj, 1.0 - frac)
        out[ys[cut], xs[cut]] = 0
    for _ in range(int(rng.integers(0, imp.max_blobs + 1))):
        centre = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
        axes = tuple(int(a) for a in rng.uniform(*imp.blob_radius_px, size=2))
        cv2.ellipse(out, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, thickness=-1)
    return out.astype(bool)


def checkerboard_view(
    model: RoTipModel,
    T_C_board: ArrayLike,
    pattern: tuple[int, int] = CHECKER_PATTERN,
    square: float = 0.002,
    px_per_square: int = 24,
) -> NDArray[np.uint8]:
    """Grayscale image of a planar checkerboard (``pattern`` inner corners) seen at a known pose.

    Rendered by the exact plane-to-image homography K [r1 r2 t], so it is only valid for a
    distortion-free sensor; the board's origin is its first inner corner.
    """
    if model.intrinsics.distorted:
        raise ValueError("checkerboard_view renders distortion-free sensors only")
    T = se3.compose(T_C_board)
    cols, rows = pattern[0] + 1, pattern[1] + 1
    tex = ((np.add.outer(np.arange(rows), np.arange(cols)) % 2) * 255).astype(np.uint8)
    tex = np.kron(tex, np.ones((px_per_square, px_per_square), np.uint8))
    tex = np.asarray(
        cv2.copyMakeBorder(
            tex, px_per_square, px_per_square, px_per_square, px_per_square, cv2.BORDER_CONSTANT, value=255
        ),
        np.uint8,
    )
    s = square / px_per_square  # metres per texture pixel
    offset = 2 * px_per_square  # texture pixel of the first inner corner
    A = np.array([[s, 0, -(offset - 0.5) * s], [0, s, -(offset - 0.5) * s], [0, 0, 1]])
    H = model.intrinsics.K @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]]) @ A
    h, w = model.image_shape
    img = cv2.warpPerspective(
        tex, H, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=128
    )
    return np.asarray(img, np.uint8)


@dataclass(frozen=True)
class CalibrationSet:
    """Synthetic Appendix-D data: checkerboard views, vertical presses, tilted presses with known normals."""

    checkerboards: list[NDArray[np.uint8]]
    vertical: list[NDArray[np.bool_]]
    tilted: list[tuple[NDArray[np.bool_], NDArray[np.float64]]]


def calibration_set(
    truth: RoTipModel,
    rng: np.random.Generator,
    n_views: int = 15,
    square: float = 0.003,
    imperfections: MaskImperfections = MaskImperfections(jitter_px=1.0, max_blobs=0, occlusion=(0.0, 0.0)),
) -> CalibrationSet:
    """What a careful calibration session on sensor ``truth`` would record."""
    views = []
    centre = np.array([(CHECKER_PATTERN[0] - 1) * square / 2, (CHECKER_PATTERN[1] - 1) * square / 2, 0.0])
    for _ in range(n_views):
        R = (
            rotation_about("x", rng.uniform(-0.5, 0.5))
            @ rotation_about("y", rng.uniform(-0.5, 0.5))
            @ rotation_about("z", rng.uniform(-0.3, 0.3))
        )
        p = (
            np.array([rng.uniform(-0.008, 0.008), rng.uniform(-0.006, 0.006), rng.uniform(0.024, 0.034)])
            - R @ centre
        )
        views.append(checkerboard_view(truth, se3.make(R, p), CHECKER_PATTERN, square))
    vertical = [
        perturb_mask(plane_press_mask(truth, [0.0, 0.0, -1.0], d), rng, imperfections)
        for d in (0.001, 0.0015, 0.002)
    ]
    tilted = []
    for axis in ("x", "y"):
        for sign in (1.0, -1.0):
            n = rotation_about(axis, sign * np.pi / 4) @ np.array([0.0, 0.0, -1.0])
            tilted.append((perturb_mask(plane_press_mask(truth, n, 0.002), rng, imperfections), n))
    return CalibrationSet(views, vertical, tilted)


def write_calibration_set(cs: CalibrationSet, truth: RoTipModel, out: Path) -> Path:
    """Lay a calibration set out as a user would record one; returns the offsets manifest."""
    (out / "checkerboard").mkdir(parents=True, exist_ok=True)
    (out / "offsets").mkdir(parents=True, exist_ok=True)
    for i, img in enumerate(cs.checkerboards):
        cv2.imwrite(str(out / "checkerboard" / f"view_{i:02d}.png"), img)
    manifest: dict[str, list[Any]] = {"vertical": [], "tilted": []}  # mask names; masks with normals
    for i, m in enumerate(cs.vertical):
        name = f"vertical_{i:02d}.png"
        cv2.imwrite(str(out / "offsets" / name), m.astype(np.uint8) * 255)
        manifest["vertical"].append(name)
    for i, (m, n) in enumerate(cs.tilted):
        name = f"tilted_{i:02d}.png"
        cv2.imwrite(str(out / "offsets" / name), m.astype(np.uint8) * 255)
        manifest["tilted"].append({"mask": name, "normal": [float(v) for v in n]})
    save_calibration(truth, out / "truth.json", notes="ground truth the synthetic set was generated from")
    return write_json(out / "offsets" / "manifest.json", manifest)
