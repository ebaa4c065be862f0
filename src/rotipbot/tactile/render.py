"""RoTip tactile images from membrane indentation, in the spirit of GelTip-style simulators.

Input is what the simulator (``SimTactileSensor``) or an analytic scene gives: the
indentation of the membrane at every pixel (metres, along the membrane's inward normal)
and which object causes it. The deformed membrane's normals come from the indentation's
gradient along the surface; an LED ring at the camera's base lights it (Phong: ambient,
diffuse, specular); the elastomer smooths sharp indenters; the image gets vignetting,
rotational motion blur while the tip spins, and camera noise. Everything that depends
only on the sensor is computed once, so a frame costs a few array passes.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from rotipbot.exceptions import InvalidInputError
from rotipbot.sensor.model import RoTipModel, membrane_map
from rotipbot.tactile.optics import Optics


@dataclass(frozen=True)
class Box:
    """Pixel box of a visible sheet edge or corner (YOLO classes 0 and 1)."""

    x0: int
    y0: int
    x1: int
    y1: int
    label: str

    def shifted(self, dx: int, dy: int) -> "Box":
        return Box(self.x0 + dx, self.y0 + dy, self.x1 + dx, self.y1 + dy, self.label)

    def clipped(self, width: int, height: int, keep: float = 0.5) -> "Box | None":
        """The part inside a width x height image; None when less than ``keep`` of it is."""
        b = Box(max(0, self.x0), max(0, self.y0), min(width, self.x1), min(height, self.y1), self.label)
        area = (self.x1 - self.x0) * (self.y1 - self.y0)
        inside = max(0, b.x1 - b.x0) * max(0, b.y1 - b.y0)
        return b if area > 0 and inside >= keep * area else None

    def yolo(self, width: int, height: int) -> tuple[int, float, float, float, float]:
        cls = 0 if self.label == "edge" else 1
        return (
            cls,
            (self.x0 + self.x1) / 2 / width,
            (self.y0 + self.y1) / 2 / height,
            (self.x1 - self.x0) / width,
            (self.y1 - self.y0) / height,
        )


@dataclass(frozen=True)
class RenderedFrame:
    image: NDArray[np.uint8]  # HxWx3, RGB
    mask: NDArray[np.bool_]  # ground-truth contact
    boxes: tuple[Box, ...]


BLUR_MIN_RAD = math.radians(0.5)  # rotation within one exposure below which a frame is still
BOX_PAD = 4  # px around an edge's pixels, so thin edges make boxes a detector can learn


def _dot(a: NDArray[np.float32], b: NDArray[np.float32]) -> NDArray[np.float32]:
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


class TactileRenderer:
    def __init__(self, model: RoTipModel, optics: Optics) -> None:
        self.model, self.optics = model, optics
        h, w = model.image_shape
        pts, valid = membrane_map(model)
        self.valid = valid
        p = np.where(valid[..., None], pts, 0.0)
        bp = model.backproject(model.pixel_grid())
        n_out = np.nan_to_num(bp.normals.reshape(h, w, 3))
        self.n = (-n_out).astype(np.float32)  # seen from inside: the normal faces the camera
        tu = np.gradient(p, axis=1)
        tv = np.gradient(p, axis=0)
        self.px_u = np.linalg.norm(tu, axis=2).astype(np.float32) + 1e-12  # metres per pixel along u
        self.px_v = np.linalg.norm(tv, axis=2).astype(np.float32) + 1e-12
        self.tu = (tu / self.px_u[..., None]).astype(np.float32)
        self.tv = (tv / self.px_v[..., None]).astype(np.float32)
        view = -p / (np.linalg.norm(p, axis=2, keepdims=True) + 1e-12)
        self.view = view.astype(np.float32)
        self.lights = []
        for led in optics.leds:
            a = math.radians(led.angle_deg)
            pos = np.array([optics.led_ring_radius * math.cos(a), optics.led_ring_radius * math.sin(a), 0.0])
            d = pos - p
            self.lights.append(
                (
                    (d / (np.linalg.norm(d, axis=2, keepdims=True) + 1e-12)).astype(np.float32),
                    np.asarray(led.rgb, np.float32),
                )
            )
        yy, xx = np.mgrid[0:h, 0:w]
        r2 = ((xx - model.intrinsics.cx) ** 2 + (yy - model.intrinsics.cy) ** 2) / (
            model.intrinsics.cx**2 + model.intrinsics.cy**2
        )
        self.vignette = (1.0 - optics.vignetting * r2).astype(np.float32)[..., None]
        apex = model.project(model.membrane.top[None])[0]
        self.axis_px = (float(apex[0]), float(apex[1]))
        self.gain = 1.0
        raw = self._shade(self.n)
        self.gain = float(
            optics.exposure / max(np.percentile(raw[self.valid], 99.5), 1e-6)
        )  # exposure set once per sensor
        self.background = raw * self.gain

    def _shade(
        self, normals: NDArray[np.float32], win: tuple[slice, slice] = (slice(None), slice(None))
    ) -> NDArray[np.float32]:
        """Phong shading of the membrane with the LED ring, in grey levels, over a window."""
        o = self.optics
        base = np.asarray(o.membrane_rgb, np.float32)
        view = self.view[win]
        img = np.full(normals.shape, o.ambient, np.float32) * base
        nv = _dot(normals, view)
        for L, rgb in self.lights:
            Lw = L[win]
            ndl = _dot(normals, Lw)
            rv = 2.0 * ndl * nv - _dot(Lw, view)  # (2 (n.l) n - l) . v
            spec = np.clip(rv, 0.0, None) ** o.shininess
            img += (
                np.clip(ndl, 0.0, None)[..., None] * (o.diffuse * rgb * base)
                + (o.specular * spec)[..., None] * rgb
            )
        img *= self.vignette[win]
        img[~self.valid[win]] = 0.0
        return img * (255.0 * self.gain)

    def _full_res(self, a: NDArray, interpolation: int) -> NDArray:
        h, w = self.model.image_shape
        if a.shape == (h, w):
            return a
        return cv2.resize(a, (w, h), interpolation=interpolation)

    def reference(self, rng: np.random.Generator | None = None) -> NDArray[np.uint8]:
        """The no-contact frame (with camera noise), as a sensor captures it with the tip free."""
        return self.render(np.zeros(self.model.image_shape, np.float32), rng=rng).image

    def radiance(self, depth: NDArray[np.floating]) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        """The still, noise-free image (float grey levels) of an indentation map and its
        contact mask: what :meth:`render` starts from, and what appearance fitting compares."""
        d = np.asarray(depth)
        if d.ndim != 2 or not np.issubdtype(d.dtype, np.floating) or not np.all(np.isfinite(d)):
            raise InvalidInputError(
                f"depth must be a finite 2-D float map, got shape {d.shape} dtype {d.dtype}"
            )
        h, w = self.model.image_shape
        if abs(d.shape[1] / d.shape[0] - w / h) > 1e-6:
            raise InvalidInputError(f"depth map {d.shape} does not have the sensor's {h}x{w} aspect")
        d = self._full_res(d.astype(np.float32), cv2.INTER_LINEAR)
        o = self.optics
        if (
            o.drape > 0 and o.drape_px > 0
        ):  # the membrane around a contact bends too: it shades, but does not touch
            draped = np.maximum(d, o.drape * cv2.GaussianBlur(d, (0, 0), o.drape_px))
        d = cv2.GaussianBlur(d, (0, 0), max(o.smoothing_px, 0.1))
        mask = (d > o.contact_threshold) & self.valid
        if o.drape > 0 and o.drape_px > 0:
            d = np.maximum(d, draped)
        img = self.background.copy()
        rows, cols = np.nonzero(d.max(axis=1) > 0)[0], np.nonzero(d.max(axis=0) > 0)[0]
        if rows.size:  # only the indented part of the membrane changes its shading
            win = (slice(max(rows[0] - 3, 0), rows[-1] + 4), slice(max(cols[0] - 3, 0), cols[-1] + 4))
            dw = d[win]
            gu = cv2.Sobel(dw, cv2.CV_32F, 1, 0, ksize=3) / 8.0 / self.px_u[win]
            gv = cv2.Sobel(dw, cv2.CV_32F, 0, 1, ksize=3) / 8.0 / self.px_v[win]
            n = self.n[win] - gu[..., None] * self.tu[win] - gv[..., None] * self.tv[win]
            n /= np.linalg.norm(n, axis=2, keepdims=True) + 1e-12
            img[win] = self._shade(n, win)
        return img, mask

    def render(
        self,
        depth: NDArray[np.floating],
        object_id: NDArray[np.integer] | None = None,
        spin_rate: float = 0.0,
        exposure: float = 1.0 / 30.0,
        rng: np.random.Generator | None = None,
        during: Sequence[NDArray[np.floating]] = (),
    ) -> RenderedFrame:
        """Tactile image of an indentation map (full resolution or a coarser grid of the same aspect).

        Motion blur comes one of two ways. ``during``: the indentation at earlier instants of
        the same exposure; the camera integrates their light, so what moved in the camera's
        frame blurs and what moved with the membrane (a sheet rolling with it) stays sharp.
        ``spin_rate`` (rad/s) alone: the whole scene is taken to stand still while the tip
        spins, so the image rotates about the tip's axis during the exposure."""
        img, mask = self.radiance(depth)
        if during:
            img = (img + sum(self.radiance(d)[0] for d in during)) / (1 + len(during))
        h, w = self.model.image_shape
        o = self.optics
        blur = abs(spin_rate) * exposure
        if blur > BLUR_MIN_RAD:
            delta = img - self.background
            acc = np.zeros_like(delta)
            k = max(3, int(math.degrees(blur)))
            for a in np.linspace(0.0, math.degrees(blur) * math.copysign(1.0, spin_rate), k):
                M = cv2.getRotationMatrix2D(self.axis_px, float(a), 1.0)
                acc += cv2.warpAffine(delta, M, (w, h), flags=cv2.INTER_LINEAR)
            img = self.background + acc / k
        if o.noise_std > 0:
            noise = (
                (rng or np.random.default_rng())
                .normal(0.0, o.noise_std, (h // 4, w // 4, 3))
                .astype(np.float32)
            )
            img += cv2.resize(noise, (w, h), interpolation=cv2.INTER_NEAREST)
        image = np.clip(img, 0, 255).astype(np.uint8)
        boxes = (
            ()
            if object_id is None
            else sheet_boxes(self._full_res(np.asarray(object_id, np.int16), cv2.INTER_NEAREST), mask)
        )
        return RenderedFrame(image=image, mask=mask, boxes=boxes)


def sheet_steps(
    object_id: NDArray[np.integer], mask: NDArray[np.bool_]
) -> Iterator[tuple[int, NDArray[np.bool_]]]:
    """Per sheet touching inside the contact, the pixels along its visible end: where the
    sheet touches the membrane next to a surface lower down (a sheet below or the support).

    ``object_id`` names the surface facing each pixel (-1: none known); the lower side need
    not touch, as the membrane bridges the step just behind an edge.
    """
    surf = object_id.astype(np.int32)
    ids = np.where(mask, surf, -1)
    for k in np.unique(ids[ids >= 0]):
        own = ids == k
        other = (surf != k) & (surf != -1)
        step = np.zeros(ids.shape, bool)
        for sl_a, sl_b in ((np.s_[:, :-1], np.s_[:, 1:]), (np.s_[:-1, :], np.s_[1:, :])):
            step[sl_a] |= own[sl_a] & other[sl_b]
            step[sl_b] |= own[sl_b] & other[sl_a]
        yield int(k), step


def edge_map(object_id: NDArray[np.integer], mask: NDArray[np.bool_], width_px: int = 5) -> NDArray[np.bool_]:
    """The sheets' ends inside the contact as a band ``width_px`` wide: the dense label a
    segmenter learns sheet edges from."""
    out = np.zeros(object_id.shape, bool)
    for _k, step in sheet_steps(object_id, mask):
        out |= step
    return cv2.dilate(out.astype(np.uint8), np.ones((width_px, width_px), np.uint8)).astype(bool)


def sheet_boxes(
    object_id: NDArray[np.integer], mask: NDArray[np.bool_], min_pixels: int = 30
) -> tuple[Box, ...]:
    """One box per visible end of a sheet inside the contact (:func:`sheet_steps`). A
    straight end is an edge; one that bends by a right angle (a sheet's corner) is a corner."""
    h, w = object_id.shape
    boxes = []
    for _k, step in sheet_steps(object_id, mask):
        n, labels, stats, _ = cv2.connectedComponentsWithStats(
            cv2.dilate(step.astype(np.uint8), np.ones((3, 3), np.uint8))
        )
        for c in range(1, n):
            x, y, bw, bh, area = stats[c]
            if area < min_pixels:
                continue
            ys, xs = np.nonzero(labels == c)
            pts = np.column_stack([xs, ys]).astype(np.float32)
            cov = np.cov((pts - pts.mean(axis=0)).T)
            ev = np.linalg.eigvalsh(cov)
            label = "corner" if ev[0] > 0.02 * ev[1] and ev[0] > 4.0 else "edge"
            pad = BOX_PAD
            boxes.append(
                Box(
                    max(0, int(x) - pad),
                    max(0, int(y) - pad),
                    min(w, int(x + bw) + pad),
                    min(h, int(y + bh) + pad),
                    label,
                )
            )
    return tuple(boxes)
