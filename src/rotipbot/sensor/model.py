"""The RoTip camera-membrane model (paper Sec. IV-B, Eq. 3-4).

Camera frame C: pinhole at the origin, z along the finger axis towards the tip. The
membrane is a hemisphere of radius r centred at o = (ox, oy, oz) on an open cylinder of
the same radius, axis parallel to z through (ox, oy), reaching ``cylinder_length`` below
the hemisphere's base. All lengths in metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotipbot.exceptions import CalibrationError, InvalidInputError
from rotipbot.geometry.checks import finite_array


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels, with OpenCV's (k1, k2, p1, p2, k3) distortion."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int = 640
    height: int = 480
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        vals = (self.fx, self.fy, self.cx, self.cy, *self.distortion)
        if not all(np.isfinite(v) for v in vals):
            raise CalibrationError("intrinsics contain NaN or inf")
        if self.fx <= 0 or self.fy <= 0:
            raise CalibrationError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        if self.width <= 0 or self.height <= 0:
            raise CalibrationError(f"image size must be positive, got {self.width}x{self.height}")
        if len(self.distortion) not in (4, 5, 8, 12, 14):
            raise CalibrationError(
                f"distortion needs 4, 5, 8, 12 or 14 coefficients, got {len(self.distortion)}"
            )

    @property
    def K(self) -> NDArray[np.float64]:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def distorted(self) -> bool:
        return any(d != 0.0 for d in self.distortion)

    def normalise(self, pixels: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pixels (N, 2) -> normalised image coordinates (x_i, y_i) (paper's K^-1 step)."""
        if self.distorted:
            out = cv2.undistortPoints(pixels.reshape(-1, 1, 2), self.K, np.array(self.distortion))
            return np.asarray(out, np.float64).reshape(-1, 2)
        return np.column_stack([(pixels[:, 0] - self.cx) / self.fx, (pixels[:, 1] - self.cy) / self.fy])

    def denormalise(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        """Normalised image coordinates (N, 2) -> pixels, applying distortion."""
        if self.distorted:
            pts = np.column_stack([xy, np.ones(len(xy))])
            px, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), self.K, np.array(self.distortion))
            return np.asarray(px, np.float64).reshape(-1, 2)
        return np.column_stack([self.fx * xy[:, 0] + self.cx, self.fy * xy[:, 1] + self.cy])


@dataclass(frozen=True)
class Membrane:
    """Hemisphere-capped open cylinder; ``offset`` is the hemisphere centre in the camera frame."""

    radius: float
    cylinder_length: float
    offset: tuple[float, float, float]

    def __post_init__(self) -> None:
        vals = (self.radius, self.cylinder_length, *self.offset)
        if len(self.offset) != 3 or not all(np.isfinite(v) for v in vals):
            raise CalibrationError("membrane radius, cylinder_length and a 3-element offset must be finite")
        if self.radius <= 0 or self.cylinder_length <= 0:
            raise CalibrationError("membrane radius and cylinder_length must be positive")
        ox, oy, oz = self.offset
        if ox * ox + oy * oy >= self.radius**2:
            raise CalibrationError(
                f"camera must sit inside the membrane: |(ox, oy)| = {np.hypot(ox, oy):.4g} m >= r"
            )
        if oz <= 0:
            raise CalibrationError(f"oz must be positive (hemisphere in front of the camera), got {oz}")

    @property
    def centre(self) -> NDArray[np.float64]:
        return np.asarray(self.offset, dtype=np.float64)

    @property
    def top(self) -> NDArray[np.float64]:
        """The fingertip's apex, where a vertical press is centred."""
        return np.asarray(self.centre + np.array([0.0, 0.0, self.radius]), np.float64)


@dataclass(frozen=True)
class Backprojection:
    """Membrane points hit by each pixel's ray; NaN and ``valid=False`` where a ray misses."""

    points: NDArray[np.float64]
    normals: NDArray[np.float64]
    valid: NDArray[np.bool_]
    on_hemisphere: NDArray[np.bool_]


@dataclass(frozen=True)
class RoTipModel:
    """One calibrated RoTip sensor: intrinsics + membrane geometry."""

    intrinsics: Intrinsics
    membrane: Membrane
    name: str = field(default="rotip", compare=False)

    @property
    def image_shape(self) -> tuple[int, int]:
        return (self.intrinsics.height, self.intrinsics.width)

    def with_offset(self, offset: ArrayLike) -> RoTipModel:
        o = finite_array(offset, "offset", (3,))
        return replace(self, membrane=replace(self.membrane, offset=(float(o[0]), float(o[1]), float(o[2]))))

    def backproject(self, pixels: ArrayLike) -> Backprojection:
        """Intersect each pixel's ray k (x_i, y_i, 1), k > 0, with the membrane (Eq. 3-4).

        The ray leaves the camera inside the cylinder, so it meets the cylinder wall exactly
        once (z = k_cyl). Below the hemisphere's base (k_cyl <= oz) that is the contact
        point, provided it lies on the membrane's length; above it the ray has entered the
        hemisphere and exits through it at the sphere's far root.
        """
        px = finite_array(pixels, "pixels", (None, 2))
        xy = self.intrinsics.normalise(px)
        ox, oy, oz = self.membrane.offset
        r = self.membrane.radius
        d = np.column_stack([xy, np.ones(len(xy))])
        a = xy[:, 0] ** 2 + xy[:, 1] ** 2
        b = xy[:, 0] * ox + xy[:, 1] * oy
        c = ox * ox + oy * oy - r * r  # < 0: camera inside the cylinder
        with np.errstate(divide="ignore"):
            k_cyl = -c / (np.sqrt(b * b - a * c) - b)  # stable positive root; inf for axial rays
        on_sphere = k_cyl > oz
        dd = 1.0 + a
        do = b + oz
        k = k_cyl.copy()
        s = on_sphere  # inside the sphere at z = oz, so the discriminant is positive there
        k[s] = (do[s] + np.sqrt(do[s] ** 2 - dd[s] * (c + oz * oz))) / dd[s]
        valid = on_sphere | (k_cyl >= oz - self.membrane.cylinder_length)
        pts = d * k[:, None]
        o = self.membrane.centre
        normals = np.where(
            on_sphere[:, None],
            (pts - o) / r,
            np.column_stack([pts[:, 0] - ox, pts[:, 1] - oy, np.zeros(len(pts))]) / r,
        )
        pts[~valid] = np.nan
        normals[~valid] = np.nan
        return Backprojection(points=pts, normals=normals, valid=valid, on_hemisphere=on_sphere & valid)

    def project(self, points: ArrayLike) -> NDArray[np.float64]:
        """Camera-frame points (N, 3), z > 0, to pixels: the inverse of ``backproject`` on the membrane."""
        p = finite_array(points, "points", (None, 3))
        if np.any(p[:, 2] <= 0):
            raise InvalidInputError("points must lie in front of the camera (z > 0)")
        with np.errstate(over="ignore", invalid="ignore"):
            px = self.intrinsics.denormalise(p[:, :2] / p[:, 2:3])
        if not np.all(np.isfinite(px)):
            raise InvalidInputError("points lie too close to the camera's plane (z ~ 0) to have a pixel")
        return px

    def pixel_grid(self) -> NDArray[np.float64]:
        """Centres of every pixel, (H*W, 2) in row-major order."""
        h, w = self.image_shape
        v, u = np.mgrid[0:h, 0:w]
        return np.column_stack([u.ravel(), v.ravel()]).astype(np.float64)


@lru_cache(maxsize=8)
def membrane_map(model: RoTipModel) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Membrane point of every pixel, (H, W, 3), and where it exists; cached per sensor."""
    bp = model.backproject(model.pixel_grid())
    h, w = model.image_shape
    return bp.points.reshape(h, w, 3), bp.valid.reshape(h, w)
