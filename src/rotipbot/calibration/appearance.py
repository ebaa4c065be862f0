"""Appearance calibration: the renderer's optics fitted to a real sensor's own frames.

Given the sensor's no-contact frame and a few presses of known geometry (flat surfaces at
known normals and depths, as the offset calibration of Appendix D makes them), the LED
directions and colours, ambient and specular terms, elastomer colour, vignetting and
exposure are fitted by least squares on the rendered images, at a quarter of the
resolution (shading varies slowly; 16x cheaper). The diffuse gain is kept: with the LED
colours it would only rescale them. Training images rendered with the result
(``rotipbot data segmentation --calibration FOLDER``) then look like that sensor.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from rotipbot.calibration.presses import Press
from rotipbot.exceptions import CalibrationDataError
from rotipbot.perception.segmentation import check_image
from rotipbot.sensor.model import RoTipModel
from rotipbot.tactile import scenes
from rotipbot.tactile.optics import Led, Optics
from rotipbot.tactile.render import TactileRenderer

SCALE = 0.25


@dataclass(frozen=True)
class AppearanceFit:
    optics: Optics
    rms_before: float  # grey levels, the starting optics against the frames
    rms_after: float
    evaluations: int


def scaled(model: RoTipModel, s: float = SCALE) -> RoTipModel:
    """The same sensor imaged at ``s`` times the resolution (pixel centres kept)."""
    i = model.intrinsics
    w, h = int(round(i.width * s)), int(round(i.height * s))
    k = replace(
        i,
        fx=i.fx * w / i.width,
        fy=i.fy * h / i.height,
        cx=(i.cx + 0.5) * w / i.width - 0.5,
        cy=(i.cy + 0.5) * h / i.height - 0.5,
        width=w,
        height=h,
    )
    return replace(model, intrinsics=k)


def _pack(o: Optics) -> NDArray[np.float64]:
    leds = [v for led in o.leds for v in (led.angle_deg, *led.rgb)]
    return np.array([*leds, o.ambient, o.specular, *o.membrane_rgb, o.vignetting, o.exposure])


def _unpack(x: NDArray[np.float64], base: Optics) -> Optics:
    n = len(base.leds)
    leds = tuple(
        Led(float(x[4 * k]), (float(x[4 * k + 1]), float(x[4 * k + 2]), float(x[4 * k + 3])))
        for k in range(n)
    )
    a = 4 * n
    return replace(
        base,
        leds=leds,
        ambient=float(x[a]),
        specular=float(x[a + 1]),
        membrane_rgb=(float(x[a + 2]), float(x[a + 3]), float(x[a + 4])),
        vignetting=float(x[a + 5]),
        exposure=float(x[a + 6]),
    )


def _bounds(base: Optics) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    lo, hi = [], []
    for led in base.leds:
        lo += [led.angle_deg - 60.0, 0.0, 0.0, 0.0]
        hi += [led.angle_deg + 60.0, 1.5, 1.5, 1.5]
    lo += [0.0, 0.0, 0.05, 0.05, 0.05, 0.0, 20.0]
    hi += [1.5, 2.0, 1.0, 1.0, 1.0, 0.95, 255.0]
    return np.array(lo), np.array(hi)


def fit_appearance(
    model: RoTipModel,
    base: Optics,
    reference: NDArray[np.uint8],
    presses: Sequence[Press],
    max_evaluations: int = 400,
) -> AppearanceFit:
    """Optics of ``base``'s form (same LED count) that render ``reference`` and ``presses``
    as the sensor took them (compared without noise); noise and smoothing are kept from
    ``base``."""
    ref = check_image(reference, model.image_shape)
    if not presses:
        raise CalibrationDataError(
            "appearance calibration needs at least one press of known geometry besides the no-contact frame"
        )
    small = scaled(model)
    size = (small.intrinsics.width, small.intrinsics.height)
    observed = [cv2.resize(ref, size, interpolation=cv2.INTER_AREA)]
    depths = [np.zeros(small.image_shape, np.float32)]
    for k, p in enumerate(presses):
        observed.append(
            cv2.resize(check_image(p.image, model.image_shape), size, interpolation=cv2.INTER_AREA)
        )
        if not 0.0 < p.depth_m < model.membrane.radius:
            raise CalibrationDataError(
                f"press {k}: depth {p.depth_m} m must lie in (0, {model.membrane.radius})"
            )
        depths.append(scenes.press(small, p.normal_C, p.depth_m, scenes.flat()).depth)
    obs = np.stack(observed).astype(np.float64)
    small_base = replace(base, smoothing_px=base.smoothing_px * SCALE)
    calls = [0]

    def residual(x: NDArray[np.float64]) -> NDArray[np.float64]:
        calls[0] += 1
        r = TactileRenderer(small, _unpack(x, small_base))
        return (np.stack([np.clip(r.radiance(d)[0], 0, 255) for d in depths]).astype(np.float64) - obs)[
            :, r.valid
        ].ravel()

    x0 = _pack(base)
    lo, hi = _bounds(base)
    x0 = np.clip(x0, lo, hi)
    before = float(np.sqrt(np.mean(residual(x0) ** 2)))
    sol = least_squares(
        residual, x0, bounds=(lo, hi), diff_step=1e-3, max_nfev=max_evaluations, x_scale="jac"
    )
    fitted = _unpack(sol.x, base)
    fitted = replace(fitted, leds=tuple(replace(led, angle_deg=led.angle_deg % 360.0) for led in fitted.leds))
    return AppearanceFit(fitted, before, float(np.sqrt(np.mean(sol.fun**2))), calls[0])
