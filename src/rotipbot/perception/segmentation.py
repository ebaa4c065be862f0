"""Contact segmentation of tactile images.

``ClassicalSegmenter`` is the baseline of Appendix A's comparison: difference to the
sensor's no-contact frame, threshold, morphology, and hole filling (a flat press changes
the shading most at its rim, little at its centre). ``OtsuBlobSegmenter`` is the naive
difference a new user tries first on another sensor: no threshold to set, one blob.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from rotipbot.exceptions import InvalidInputError


def check_image(image: NDArray[Any], shape: tuple[int, int]) -> NDArray[np.uint8]:
    """A HxWx3 uint8 tactile frame of the sensor's size, or an error saying what is wrong."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise InvalidInputError(f"tactile image must be uint8, got {img.dtype}")
    if img.ndim != 3 or img.shape[2] != 3 or min(img.shape[:2]) < 16:
        raise InvalidInputError(
            f"tactile image must be HxWx3 (RGB), at least 16 px a side, got shape {img.shape}"
        )
    if img.shape[:2] != shape:
        raise InvalidInputError(
            f"tactile image must be {shape[0]}x{shape[1]}, got {img.shape[0]}x{img.shape[1]}"
        )
    return img


def _frame_and_reference(
    image: NDArray[Any], reference: NDArray[Any] | None, who: str
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """A frame and its sensor's no-contact frame of the same size, or an error naming what
    ``who`` (a segmenter that compares the two) was not given."""
    if reference is None:
        raise InvalidInputError(f"{who} needs the sensor's no-contact frame (reference)")
    ref = check_image(reference, np.shape(reference)[:2])
    return check_image(image, ref.shape[:2]), ref


@dataclass(frozen=True)
class ClassicalSegmenter:
    """Called like every segmenter: ``(frame, the sensor's no-contact frame) -> mask``."""

    threshold: float = 14.0  # grey levels of summed channel difference
    min_area_px: int = 60

    def __call__(self, image: NDArray[np.uint8], reference: NDArray[np.uint8] | None) -> NDArray[np.bool_]:
        img, ref = _frame_and_reference(image, reference, "the classical segmenter")
        diff = np.abs(
            cv2.GaussianBlur(img.astype(np.int16), (5, 5), 0)
            - cv2.GaussianBlur(ref.astype(np.int16), (5, 5), 0)
        ).sum(axis=2)
        m = (diff > self.threshold).astype(np.uint8)
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (9, 9)))
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5)))
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        filled = np.zeros_like(m)
        for c in contours:
            if cv2.contourArea(c) >= self.min_area_px:
                cv2.drawContours(filled, [c], -1, 1, thickness=-1)
        return filled.astype(bool)


@dataclass(frozen=True)
class OtsuBlobSegmenter:
    """The summed absolute difference to the no-contact frame, blurred, split by Otsu's
    threshold, and its largest blob: it adapts its threshold to each frame, so it needs no
    tuning to a sensor, and assumes one contact."""

    blur_sigma_px: float = 3.0

    def __call__(self, image: NDArray[np.uint8], reference: NDArray[np.uint8] | None) -> NDArray[np.bool_]:
        img, ref = _frame_and_reference(image, reference, "the Otsu segmenter")
        d = cv2.GaussianBlur(
            np.abs(img.astype(np.float32) - ref.astype(np.float32)).sum(axis=2), (0, 0), self.blur_sigma_px
        )
        top = float(d.max())
        if top <= 0.0:  # the frame is its reference: nothing touches
            return np.zeros(d.shape, bool)
        _, m = cv2.threshold((d * (255.0 / top)).astype(np.uint8), 0, 1, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(m)
        if n <= 1:
            return np.zeros(d.shape, bool)
        out: NDArray[np.bool_] = labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        return out
