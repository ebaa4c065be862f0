"""Contact mask -> contact-plane normal (paper Sec. IV-B, Fig. 5).

Boundary pixels of the segmented contact are back-projected onto the membrane; for a
flat object pressed into the soft tip that boundary is where the object's plane cuts the
membrane, so a plane through those points is the object's surface.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotipbot.exceptions import MaskError, PlaneFitError
from rotipbot.perception.plane_fit import Plane, fit_plane_ransac
from rotipbot.sensor.model import RoTipModel

MIN_CONTACT_AREA_PX = 50
MAX_BOUNDARY_POINTS = 1500
MIN_BOUNDARY_POINTS = 12  # distinct pixels: fewer fix no plane
MIN_SPREAD = 0.05  # of the membrane radius, across the boundary's main direction
MIN_CAMERA_DISTANCE = 0.2  # of the radius: a plane through the camera is a straight line in the image


@dataclass(frozen=True)
class ContactPlane:
    """The fitted contact plane in the camera frame; ``normal`` points from the object into the sensor."""

    normal: NDArray[np.float64]
    point: NDArray[np.float64]
    plane: Plane
    boundary_px: NDArray[np.float64]
    area_px: int


def check_mask(
    mask: ArrayLike, model: RoTipModel, min_area_px: int = MIN_CONTACT_AREA_PX
) -> NDArray[np.uint8]:
    """A 0/1 uint8 copy of a binary contact mask of the sensor's size, or a MaskError saying why not."""
    m = np.asarray(mask)
    if m.shape != model.image_shape:
        h, w = model.image_shape
        raise MaskError(
            f"contact mask must be {h}x{w} (rows x cols) for sensor '{model.name}', got shape {m.shape}"
        )
    if m.dtype != np.bool_ and not np.issubdtype(m.dtype, np.integer):
        raise MaskError(f"contact mask must be bool or integer, got dtype {m.dtype}")
    out: NDArray[np.uint8] = (m != 0).astype(np.uint8)
    area = int(out.sum())
    if area == 0:
        raise MaskError("contact mask is empty: nothing touches the sensor")
    if area < min_area_px:
        raise MaskError(f"contact area of {area} px is below the minimum of {min_area_px} px")
    return out


def boundary_pixels(
    mask01: NDArray[np.uint8], max_points: int = MAX_BOUNDARY_POINTS, largest_only: bool = True
) -> NDArray[np.float64]:
    """Outer contour pixels of the contact, without those on the image border.

    A flat object makes one connected contact, so by default only the largest region is
    used: detached false positives of the segmenter never reach the plane fit (RANSAC
    still rejects what is attached to it). The image border is where the contact leaves
    the field of view, not where it ends.
    """
    contours, _ = cv2.findContours(mask01, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.empty((0, 2))
    if largest_only:
        contours = [max(contours, key=cv2.contourArea)]
    px: NDArray[np.float64] = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.float64)
    h, w = mask01.shape
    inside = (px[:, 0] > 0) & (px[:, 0] < w - 1) & (px[:, 1] > 0) & (px[:, 1] < h - 1)
    px = px[inside]
    if len(px) > max_points:
        px = px[np.linspace(0, len(px) - 1, max_points).astype(int)]
    return px


def estimate_contact_plane(
    mask: ArrayLike,
    model: RoTipModel,
    rng: np.random.Generator | None = None,
    threshold: float = 2.5e-4,
    min_area_px: int = MIN_CONTACT_AREA_PX,
) -> ContactPlane:
    """Contact plane of one tactile frame: boundary -> membrane points -> RANSAC plane."""
    m = check_mask(mask, model, min_area_px)
    px = boundary_pixels(m)
    bp = model.backproject(px) if len(px) else None
    n_distinct = 0 if bp is None else len(np.unique(px[bp.valid], axis=0))
    if n_distinct < MIN_BOUNDARY_POINTS:
        raise PlaneFitError(
            f"the contact boundary has {n_distinct} distinct points on the membrane (at least {MIN_BOUNDARY_POINTS} fix a plane)"
        )
    assert bp is not None  # n_distinct > 0
    pts = bp.points[bp.valid]
    r = model.membrane.radius
    spread = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False) / np.sqrt(len(pts))
    if spread[1] < MIN_SPREAD * r:
        raise PlaneFitError(
            f"the contact boundary is nearly a line on the membrane (spread {spread[1] * 1e3:.2f} mm): no plane"
        )
    plane = fit_plane_ransac(pts, threshold, rng if rng is not None else np.random.default_rng(0))
    if abs(plane.normal @ plane.point) < MIN_CAMERA_DISTANCE * r:  # the camera sits at the origin
        raise PlaneFitError(
            "the fitted plane passes through the camera: the boundary is a straight line in the image "
            "(the edge of a mask or of the field of view), not where a surface cuts the membrane"
        )
    n = plane.normal if plane.normal @ (model.membrane.centre - plane.point) > 0 else -plane.normal
    return ContactPlane(
        normal=n, point=plane.point, plane=plane, boundary_px=px[bp.valid], area_px=int(m.sum())
    )
