"""Windows around the contact: thin sheets' ends are a few pixels wide, so the models that
find them look at the contact at (near) full resolution instead of at a downscaled frame."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

PAD_GREY = 114  # what a window shows outside the image (ultralytics' letterbox grey)


def contact_centre(mask: NDArray[np.bool_]) -> tuple[float, float]:
    """Centroid (u, v) of a contact mask; the image centre where nothing touches."""
    v, u = np.nonzero(mask)
    if not len(u):
        return ((mask.shape[1] - 1) / 2, (mask.shape[0] - 1) / 2)
    return (float(u.mean()), float(v.mean()))


def window_origin(centre: tuple[float, float], size: int, step: int = 1) -> tuple[int, int]:
    """Top-left corner of the ``size`` window centred on ``centre``, on a grid of ``step``
    pixels (so that a window seen at 1/step scale lines up with the frame at that scale)."""
    return (
        step * int(round((centre[0] - size / 2) / step)),
        step * int(round((centre[1] - size / 2) / step)),
    )


def crop_window(
    image: NDArray[Any], centre: tuple[float, float], size: int, step: int = 1, fill: float = PAD_GREY
) -> tuple[NDArray[Any], tuple[int, int]]:
    """``size`` x ``size`` window centred on ``centre`` (``fill`` where it leaves the image) and
    its top-left corner."""
    h, w = image.shape[:2]
    x0, y0 = window_origin(centre, size, step)
    out = np.full((size, size, *image.shape[2:]), fill, image.dtype)
    sx0, sy0, sx1, sy1 = max(0, x0), max(0, y0), min(w, x0 + size), min(h, y0 + size)
    if sx1 > sx0 and sy1 > sy0:
        out[sy0 - y0 : sy1 - y0, sx0 - x0 : sx1 - x0] = image[sy0:sy1, sx0:sx1]
    return out, (x0, y0)


def paste_window(
    window: NDArray[np.float32], origin: tuple[int, int], shape: tuple[int, int], fill: float
) -> NDArray[np.float32]:
    """A window's values placed into an array of ``shape`` (the frame at the window's scale,
    ``origin`` in that scale's pixels), ``fill`` elsewhere."""
    out = np.full(shape, fill, np.float32)
    x0, y0 = origin
    h, w = window.shape
    sx0, sy0, sx1, sy1 = max(0, x0), max(0, y0), min(shape[1], x0 + w), min(shape[0], y0 + h)
    if sx1 > sx0 and sy1 > sy0:
        out[sy0:sy1, sx0:sx1] = window[sy0 - y0 : sy1 - y0, sx0 - x0 : sx1 - x0]
    return out
