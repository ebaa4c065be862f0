"""Analytic scenes pressed into a RoTip: what touches the membrane, where, and how deep.

An object lies in its own frame (a, b, c): c along its surface normal, pointing at the
sensor. Its top surface is a height field c = top(a, b), and ``owner(a, b)`` names the
sheet (index) or object (-2) that forms it. The object is pressed so that the membrane's
most exposed point sits ``press`` metres below the highest part of the surface; the
indentation of each membrane point is how far it would lie inside the object. The tip's
spin turns the object about the tip's axis (the camera spins with the membrane).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotipbot.geometry import align, rotation_about
from rotipbot.geometry.checks import unit_vector
from rotipbot.sensor.model import RoTipModel, membrane_map

HeightField = Callable[
    [NDArray[np.float64], NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.int16]]
]


@dataclass(frozen=True)
class Contact:
    depth: NDArray[np.float32]  # HxW indentation (m)
    object_id: NDArray[np.int16]  # HxW, -1 where nothing touches
    surface_id: NDArray[
        np.int16
    ]  # HxW, what faces each membrane pixel, touching or not (-1: off the membrane)


def flat() -> HeightField:
    return lambda a, b: (np.zeros_like(a), np.full(a.shape, -2, np.int16))


def sheet_stack(edges: Sequence[tuple[float, float]], thickness: float, corner: bool = False) -> HeightField:
    """Sheets stacked on a flat support; sheet k covers a >= edge_k (rotated by angle_k),
    or, with ``corner``, the quadrant beyond a right-angled corner at that place."""

    def field(
        a: NDArray[np.float64], b: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.int16]]:
        top = np.zeros_like(a)
        owner = np.full(a.shape, -2, np.int16)
        for k, (offset, angle) in enumerate(edges):
            ca, sa = np.cos(angle), np.sin(angle)
            u = (a * ca + b * sa) - offset
            v = -a * sa + b * ca
            inside = (u >= np.abs(v)) if corner else (u >= 0)
            top = np.where(inside, top + thickness, top)
            owner = np.where(inside, np.int16(k), owner)
        return top, owner

    return field


def sphere(radius: float) -> HeightField:
    """A ball (the indenter of GelSight-style calibrations), centred on the object's axis."""

    def field(
        a: NDArray[np.float64], b: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.int16]]:
        r2 = radius**2 - a**2 - b**2
        return np.where(r2 > 0, np.sqrt(np.clip(r2, 0.0, None)), -1.0), np.full(a.shape, -2, np.int16)

    return field


def woven(amplitude: float = 1.5e-4, period: float = 1.2e-3) -> HeightField:
    """A plain-weave fabric: crossing sinusoidal yarns."""

    def field(
        a: NDArray[np.float64], b: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.int16]]:
        k = 2 * np.pi / period
        top = amplitude * 0.5 * (np.sin(k * a) * np.sign(np.sin(k * b / 2)) + 1.0) + amplitude * 0.5 * (
            np.sin(k * b) + 1.0
        )
        return top, np.full(a.shape, -2, np.int16)

    return field


def press(
    model: RoTipModel,
    normal_C: ArrayLike,
    press_depth: float,
    field: HeightField,
    spin: float = 0.0,
    shift: ArrayLike = (0.0, 0.0),
) -> Contact:
    """Indentation map of ``field`` pressed into the sensor along ``-normal_C`` (camera frame)."""
    pts, valid = membrane_map(model)
    n = unit_vector(normal_C, "normal_C")
    o = model.membrane.centre
    R = align(np.array([0.0, 0.0, 1.0]), n)  # object frame -> camera frame, c along n
    R = rotation_about("z", -spin) @ R if spin else R
    q = (
        np.where(valid[..., None], pts, o) - o
    ) @ R  # membrane points in the object frame (origin at the tip centre)
    a, b, c = q[..., 0] - shift[0], q[..., 1] - shift[1], q[..., 2]
    top, owner = field(a, b)
    lowest = float(c[valid].min())
    base = lowest + press_depth - float(top[valid].max())
    depth = np.clip(base + top - c, 0.0, None)
    depth[~valid] = 0.0
    surface = np.where(valid, owner, np.int16(-1)).astype(np.int16)
    return Contact(
        depth=depth.astype(np.float32),
        object_id=np.where(depth > 0, owner, np.int16(-1)).astype(np.int16),
        surface_id=surface,
    )
