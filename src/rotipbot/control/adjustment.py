"""Pose corrections the paper derives from touch (Sec. IV-B pose adjustment, Sec. IV-C).

Frames follow the paper: the end-effector's z-axis is its approach direction and the two
tips lie along its x-axis, ``spacing`` apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotipbot.exceptions import InvalidInputError
from rotipbot.geometry import align, rotation_about, se3
from rotipbot.geometry.checks import finite_array, transform, unit_vector


def align_reference_to_contact(T_ref: ArrayLike, contact_normal_W: ArrayLike) -> NDArray[np.float64]:
    """Algorithm 1, line 12: T_ref <- T_ref [R, 0], with R turning the approach axis onto the surface.

    ``contact_normal_W`` points out of the object towards the sensor (as estimated from a
    tactile frame and expressed in the world); the refined reference approaches along its
    opposite, so that the surface is met square-on and both tips touch.
    """
    T = transform(T_ref, "T_ref")
    n_ref = T[:3, :3].T @ unit_vector(contact_normal_W, "contact_normal_W")
    R = align(np.array([0.0, 0.0, 1.0]), -n_ref)
    return T @ se3.make(R)


@dataclass(frozen=True)
class ContinuousAdjustment:
    """(beta, dx, dz) of Sec. IV-C: rotation about local y (rad), translations along local x, z (m)."""

    beta: float
    dx: float
    dz: float

    @property
    def matrix(self) -> NDArray[np.float64]:
        """The adjustment as a transform in the local (end-effector) frame."""
        return se3.make(rotation_about("y", self.beta), [self.dx, 0.0, self.dz])

    def apply(self, T_W_local: ArrayLike) -> NDArray[np.float64]:
        """Adjusted pose in the world: the local-frame correction post-multiplied onto T_W_local."""
        return transform(T_W_local, "T_W_local") @ self.matrix


def continuous_adjustment(n_layers: int, thickness: float, spacing: float) -> ContinuousAdjustment:
    """beta = asin(n h / l), dx = -l/2 (1 - cos beta), dz = -l/2 sin beta, for n fed layers."""
    if isinstance(n_layers, bool) or not isinstance(n_layers, (int, np.integer)) or n_layers < 0:
        raise InvalidInputError(f"n_layers must be a non-negative integer, got {n_layers!r}")
    h = float(finite_array(thickness, "thickness"))
    l = float(finite_array(spacing, "spacing"))  # noqa: E741 - the paper's symbol
    if h < 0 or l <= 0:
        raise InvalidInputError(f"thickness must be >= 0 and spacing > 0, got h={h}, l={l}")
    ratio = n_layers * h / l
    if ratio > 1:
        raise InvalidInputError(
            f"{n_layers} layers of {h} m exceed the tip spacing {l} m: asin(n h / l) undefined"
        )
    beta = float(np.arcsin(ratio))
    return ContinuousAdjustment(beta=beta, dx=-l / 2 * (1 - np.cos(beta)), dz=-l / 2 * np.sin(beta))
