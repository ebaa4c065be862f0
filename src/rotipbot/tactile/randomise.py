"""Domain randomisation: training images that look like many sensors, not one render.

Two levels. :func:`draw_optics` perturbs the renderer's optics around a sensor's
(calibrated) values: LED directions and colours, or a new LED palette altogether, the
shading terms, the elastomer's colour, vignetting, noise and smoothing.
:class:`Appearance` then changes the finished images as a camera and a used membrane do:
exposure and white balance, gel texture and dust (shared by a frame and its no-contact
reference: they belong to the same sensor), and per image sensor noise, defocus and JPEG
compression; :func:`drift` makes the reference differ from the frame as it does on a rig
(the light changes a little, the reference is misregistered by a pixel). Every range is a field of :class:`Randomisation`, recorded in each dataset's
manifest.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import NDArray

from rotipbot.exceptions import InvalidInputError
from rotipbot.tactile.optics import Led, Optics


@dataclass(frozen=True)
class Randomisation:
    """Ranges, uniform unless said otherwise; a factor range multiplies the sensor's value."""

    new_palette: float = (
        0.5  # probability of a new LED ring (2-4 LEDs of random hues) instead of the sensor's, perturbed
    )
    led_count: tuple[int, int] = (2, 4)
    led_angle_deg: float = 25.0  # each LED moves round the ring by up to this much
    led_gain: tuple[float, float] = (0.7, 1.3)  # per LED and channel
    ambient: tuple[float, float] = (0.5, 2.0)
    diffuse: tuple[float, float] = (0.7, 1.3)
    specular: tuple[float, float] = (0.0, 2.0)
    shininess: tuple[float, float] = (6.0, 30.0)  # absolute
    membrane_gain: tuple[float, float] = (0.75, 1.25)  # per channel
    vignetting: tuple[float, float] = (0.0, 0.7)  # absolute
    noise_std: tuple[float, float] = (0.5, 5.0)  # grey levels, absolute
    smoothing_px: tuple[float, float] = (1.0, 4.0)  # absolute
    drape_px: tuple[float, float] = (0.0, 14.0)  # absolute
    drape: tuple[float, float] = (0.0, 0.9)  # absolute
    exposure: tuple[float, float] = (0.6, 1.4)
    white_balance: tuple[float, float] = (0.8, 1.2)  # per channel
    texture: tuple[float, float] = (0.0, 0.08)  # amplitude of low-frequency multiplicative gel texture
    dust: tuple[int, int] = (0, 30)  # dark specks on the membrane
    blur_sigma_px: tuple[float, float] = (0.0, 1.5)  # defocus
    jpeg: float = 0.5  # probability of JPEG compression
    jpeg_quality: tuple[int, int] = (40, 95)
    drift_gain: tuple[float, float] = (
        0.94,
        1.06,
    )  # per channel: the light changed since the reference was taken
    drift_field: tuple[float, float] = (0.0, 0.05)  # amplitude of a smooth illumination change since then
    drift_shift_px: float = 1.5  # the reference misregistered by up to this much


def _u(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    return float(rng.uniform(*lo_hi)) if lo_hi[1] > lo_hi[0] else float(lo_hi[0])


def draw_optics(base: Optics, rng: np.random.Generator, r: Randomisation = Randomisation()) -> Optics:
    """Optics drawn around ``base`` within the ranges of ``r``."""
    if rng.random() < r.new_palette:
        n = int(rng.integers(r.led_count[0], r.led_count[1] + 1))
        start, hue0 = rng.uniform(0, 360), rng.uniform(0, 1)
        leds = tuple(
            Led(
                (start + 360.0 * k / n + rng.uniform(-r.led_angle_deg, r.led_angle_deg)) % 360.0,
                tuple(
                    float(c)
                    for c in colorsys.hsv_to_rgb(
                        (hue0 + k / n + rng.uniform(-0.08, 0.08)) % 1.0, rng.uniform(0.5, 0.9), 1.0
                    )
                ),
            )  # type: ignore[arg-type]
            for k in range(n)
        )
    else:
        leds = tuple(
            Led(
                (led.angle_deg + rng.uniform(-r.led_angle_deg, r.led_angle_deg)) % 360.0,
                tuple(float(min(1.0, c * _u(rng, r.led_gain))) for c in led.rgb),
            )  # type: ignore[arg-type]
            for led in base.leds
        )
    return replace(
        base,
        leds=leds,
        ambient=base.ambient * _u(rng, r.ambient),
        diffuse=base.diffuse * _u(rng, r.diffuse),
        specular=base.specular * _u(rng, r.specular),
        shininess=_u(rng, r.shininess),
        membrane_rgb=tuple(float(min(1.0, c * _u(rng, r.membrane_gain))) for c in base.membrane_rgb),  # type: ignore[arg-type]
        vignetting=_u(rng, r.vignetting),
        noise_std=_u(rng, r.noise_std),
        smoothing_px=_u(rng, r.smoothing_px),
        drape_px=_u(rng, r.drape_px),
        drape=_u(rng, r.drape),
    )


def drift(
    reference: NDArray[np.uint8], rng: np.random.Generator, r: Randomisation = Randomisation()
) -> NDArray[np.uint8]:
    """The reference as it differs from a later frame of the same sensor on a real rig: a
    little brighter or darker per channel, smoothly re-lit, shifted by a pixel or so."""
    h, w = reference.shape[:2]
    field = np.ones((h, w), np.float32)
    amp = _u(rng, r.drift_field)
    if amp > 0:
        field += amp * cv2.resize(
            rng.normal(0.0, 1.0, (3, 4)).astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC
        )
    gain = np.array([_u(rng, r.drift_gain) for _ in range(3)], np.float32)
    x = reference.astype(np.float32) * gain * field[..., None]
    if r.drift_shift_px > 0:
        M = np.float32(
            [
                [1, 0, rng.uniform(-r.drift_shift_px, r.drift_shift_px)],
                [0, 1, rng.uniform(-r.drift_shift_px, r.drift_shift_px)],
            ]
        )
        x = cv2.warpAffine(x, M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return np.clip(x, 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class Appearance:
    """One sensor's camera and membrane wear, drawn once and applied to each of its images."""

    gain: NDArray[np.float32]  # per channel: exposure x white balance
    texture: NDArray[np.float32]  # HxW multiplicative
    blur_sigma_px: float
    jpeg_quality: int | None

    @staticmethod
    def draw(
        shape: tuple[int, int], rng: np.random.Generator, r: Randomisation = Randomisation()
    ) -> Appearance:
        h, w = shape
        gain = (_u(rng, r.exposure) * np.array([_u(rng, r.white_balance) for _ in range(3)])).astype(
            np.float32
        )
        amp = _u(rng, r.texture)
        tex = np.ones(shape, np.float32)
        if amp > 0:
            cells = rng.normal(0.0, 1.0, (max(2, h // 24), max(2, w // 24))).astype(np.float32)
            tex += amp * cv2.resize(cells, (w, h), interpolation=cv2.INTER_CUBIC)
        n_dust = int(rng.integers(r.dust[0], r.dust[1] + 1)) if r.dust[1] > 0 else 0
        for _ in range(n_dust):
            cv2.circle(
                tex,
                (int(rng.integers(0, w)), int(rng.integers(0, h))),
                int(rng.integers(1, 5)),
                float(rng.uniform(0.3, 0.9)),
                -1,
            )
        quality = (
            int(rng.integers(r.jpeg_quality[0], r.jpeg_quality[1] + 1)) if rng.random() < r.jpeg else None
        )
        return Appearance(gain, np.clip(tex, 0.0, None), _u(rng, r.blur_sigma_px), quality)

    def apply(self, image: NDArray[np.uint8]) -> NDArray[np.uint8]:
        if image.ndim != 3 or image.shape[:2] != self.texture.shape:
            raise InvalidInputError(
                f"image {image.shape} does not match the appearance's {self.texture.shape}"
            )
        x = image.astype(np.float32) * self.gain * self.texture[..., None]
        if self.blur_sigma_px > 0.3:
            x = cv2.GaussianBlur(x, (0, 0), self.blur_sigma_px)
        out = np.clip(x, 0, 255).astype(np.uint8)
        if self.jpeg_quality is not None:
            ok, buf = cv2.imencode(".jpg", out[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
            out = cv2.imdecode(buf, cv2.IMREAD_COLOR)[:, :, ::-1].copy() if ok else out
        return out
