"""Where a RoTip sits on the gripper and how its spin moves the camera.

The tip frame has its origin at the hemisphere centre and its z-axis along the finger's
spin axis, out through the apex; the camera rides inside the tip, so p_tip = p_C - o.
The spin is unlimited: any real angle (radians, possibly many turns) is accepted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotipbot.geometry import rotation_about, se3
from rotipbot.geometry.checks import finite_array, transform
from rotipbot.sensor.model import RoTipModel


@dataclass(frozen=True)
class FingerMount:
    """Pose of a finger's tip frame at spin angle 0, in the end-effector frame E."""

    T_E_tip0: tuple[tuple[float, ...], ...]

    @classmethod
    def from_matrix(cls, T: ArrayLike) -> FingerMount:
        return cls(tuple(tuple(float(v) for v in row) for row in transform(T, "T_E_tip0")))

    @classmethod
    def at(cls, position: ArrayLike) -> FingerMount:
        """A finger whose spin axis is parallel to the end-effector z-axis."""
        return cls.from_matrix(se3.make(p=position))

    @property
    def matrix(self) -> NDArray[np.float64]:
        return np.array(self.T_E_tip0)

    def T_E_tip(self, spin: float) -> NDArray[np.float64]:
        s = float(finite_array(spin, "spin angle"))
        return self.matrix @ se3.make(rotation_about("z", s))

    def T_E_C(self, model: RoTipModel, spin: float) -> NDArray[np.float64]:
        """Camera frame of ``model`` in the end-effector frame at a given spin angle."""
        return self.T_E_tip(spin) @ se3.make(p=-model.membrane.centre)

    def direction_to_ee(self, v_C: ArrayLike, spin: float) -> NDArray[np.float64]:
        """A camera-frame direction (e.g. a contact normal) expressed in E."""
        return self.T_E_tip(spin)[:3, :3] @ finite_array(v_C, "direction", (3,))
