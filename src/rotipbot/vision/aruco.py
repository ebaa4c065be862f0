"""ArUco corner pose from RGB-D (paper Sec. IV-A).

The marker's pose from the RGB image alone is poor at range (a 2 cm square spans few
pixels, and its tilt is ill-conditioned), so it is refined with the depth image: a plane
fitted to the depth in a patch larger than the marker gives the rotation's normal, and
the depth at the marker's centre gives the translation.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from rotipbot.exceptions import InvalidInputError, RotipbotError
from rotipbot.geometry import align, se3
from rotipbot.perception.plane_fit import fit_plane_ransac

DICTIONARY = cv2.aruco.DICT_4X4_50


class MarkerNotFoundError(RotipbotError):
    pass


@dataclass(frozen=True)
class MarkerPose:
    T_C_M: NDArray[np.float64]  # marker in the camera frame (OpenCV axes)
    corners_px: NDArray[np.float64]  # 4 x 2, OpenCV's order
    refined: bool  # whether the depth refinement was applied


MAX_DEPTH_M = 10.0  # an RGB-D camera on a wrist sees nothing farther; more means millimetres


def _check_rgbd(rgb: NDArray, depth: NDArray | None, K: NDArray, marker_length: float) -> None:
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise InvalidInputError(f"rgb must be HxWx3 uint8, got shape {rgb.shape} dtype {rgb.dtype}")
    if depth is not None:
        if depth.shape != rgb.shape[:2]:
            raise InvalidInputError(f"depth shape {depth.shape} does not match the rgb image {rgb.shape[:2]}")
        if not np.issubdtype(depth.dtype, np.floating):
            raise InvalidInputError(
                f"depth must be float metres, got dtype {depth.dtype} (a z16 image is millimetres: scale it)"
            )
        finite = depth[np.isfinite(depth)]
        if finite.size and (finite.max() > MAX_DEPTH_M or finite.min() < 0):
            raise InvalidInputError(
                f"depth must be metres in [0, {MAX_DEPTH_M}] (0: no reading), got {finite.min():.4g}..{finite.max():.4g}"
            )
    K = np.asarray(K)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise InvalidInputError("K must be a finite 3x3 camera matrix")
    h, w = rgb.shape[:2]
    if not (
        K[0, 0] > 0
        and K[1, 1] > 0
        and 0 <= K[0, 2] <= w
        and 0 <= K[1, 2] <= h
        and np.allclose(K[2], [0, 0, 1])
    ):
        raise InvalidInputError(
            f"K is not a camera matrix for a {w}x{h} image (positive focal lengths, principal point inside, last row 0 0 1): {K.tolist()}"
        )
    if not (np.isfinite(marker_length) and 0.003 <= marker_length <= 1.0):
        raise InvalidInputError(f"marker_length must be 3 mm..1 m (metres), got {marker_length}")


def detect_marker(
    rgb: NDArray[np.uint8],
    K: NDArray[np.float64],
    marker_length: float,
    marker_id: int = 0,
    depth: NDArray[np.float32] | None = None,
    patch_scale: float = 3.0,
    rng: np.random.Generator | None = None,
) -> MarkerPose:
    """Marker ``marker_id``'s pose; with ``depth`` (metres, 0 = no reading) refined by a plane fit."""
    _check_rgbd(rgb, depth, K, marker_length)
    detector = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(DICTIONARY), cv2.aruco.DetectorParameters()
    )
    corners, ids, _ = detector.detectMarkers(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
    if ids is None or marker_id not in ids.ravel():
        raise MarkerNotFoundError(
            f"ArUco marker {marker_id} not visible (occluded, out of view or too small)"
        )
    c = corners[list(ids.ravel()).index(marker_id)].reshape(4, 2).astype(np.float64)
    s = marker_length / 2
    obj = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]], np.float64)  # IPPE_SQUARE's order
    ok, rvec, tvec = cv2.solvePnP(obj, c, np.asarray(K, np.float64), None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok or not (
        np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))
    ):  # IPPE can fail on a fronto-parallel square
        ok, rvec, tvec = cv2.solvePnP(obj, c, np.asarray(K, np.float64), None, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok or not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
        raise MarkerNotFoundError("solvePnP failed on the marker's corners")
    T = se3.make(cv2.Rodrigues(rvec)[0], tvec.ravel())
    if depth is None:
        return MarkerPose(T, c, False)
    return MarkerPose(refine_with_depth(T, c, depth, K, patch_scale, rng), c, True)


def refine_with_depth(
    T_C_M: NDArray[np.float64],
    corners_px: NDArray[np.float64],
    depth: NDArray[np.float32],
    K: NDArray[np.float64],
    patch_scale: float = 3.0,
    rng: np.random.Generator | None = None,
) -> NDArray[np.float64]:
    """Rotate the marker onto the depth plane around it and put it at the measured depth."""
    centre = corners_px.mean(axis=0)
    half = patch_scale * np.abs(corners_px - centre).max()
    h, w = depth.shape
    u0, u1 = int(max(0, centre[0] - half)), int(min(w, centre[0] + half + 1))
    v0, v1 = int(max(0, centre[1] - half)), int(min(h, centre[1] + half + 1))
    v, u = np.mgrid[v0:v1, u0:u1]
    z = depth[v0:v1, u0:u1].astype(np.float64)
    ok = np.isfinite(z) & (z > 0)
    if ok.sum() < 50:
        raise MarkerNotFoundError(
            f"only {int(ok.sum())} depth readings around the marker: cannot refine its pose"
        )
    Kinv = np.linalg.inv(K)
    rays = np.column_stack([u[ok], v[ok], np.ones(ok.sum())]) @ Kinv.T
    pts = rays * z[ok][:, None]
    plane = fit_plane_ransac(pts, 0.002, rng if rng is not None else np.random.default_rng(0))
    n = plane.normal if plane.normal[2] < 0 else -plane.normal  # towards the camera, like the marker's z
    R = align(T_C_M[:3, :3][:, 2], n) @ T_C_M[:3, :3]
    ray = Kinv @ np.array([centre[0], centre[1], 1.0])
    t = ray * (plane.normal @ plane.point) / (plane.normal @ ray)  # the centre's ray meets the fitted plane
    return se3.make(R, t)
