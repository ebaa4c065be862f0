"""The paper's Table II baselines for reaching two-finger contact from the vision estimate.

vision: go to the estimated surface pose; vision + force (WA, without adjustment): creep
along the approach axis until the wrist senses contact; vision + force: then align to the
plane the wrist force implies and approach again; vision + force + tactile: Algorithm 1.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rotipbot.control.adjustment import align_reference_to_contact
from rotipbot.control.episode import Abort, Episode
from rotipbot.exceptions import InvalidInputError
from rotipbot.geometry import se3

CONTACT_METHODS = ("vision", "vision+force (WA)", "vision+force", "vision+force+tactile")
FORCE_CONTACT_N = 3.0  # N of wrist force change that counts as contact (above noise and inertia)


def force_contact(ep: Episode, speed: float = 0.01, max_steps: int = 400) -> NDArray[np.float64] | None:
    """Creep along the approach axis until the wrist force changes by FORCE_CONTACT_N
    (3 readings in a row); returns that change (world frame), None if nothing was felt."""
    rig = ep.rig
    bias = ep.wrist_force_W(10)
    above, f = 0, None
    for _ in range(max_steps):
        f = ep.wrist_force_W(1) - bias
        above = above + 1 if np.linalg.norm(f) > FORCE_CONTACT_N else 0
        if above >= 3:
            break
        rig.arm.send_twist(np.concatenate([rig.arm.pose()[:3, 2] * speed, np.zeros(3)]))
        ep.sleep("approach", 0.01)
    rig.arm.send_twist(np.zeros(6))
    ep.sleep("approach", 0.05)
    return f if above >= 3 else None


def contact_trial(ep: Episode, method: str, views: Sequence[NDArray[np.float64]]) -> dict[str, Any]:
    """Table II: after the vision estimate, does one finger / do both touch?"""
    if method not in CONTACT_METHODS:
        raise InvalidInputError(
            f"unknown contact method {method!r}: choose from {', '.join(CONTACT_METHODS)}"
        )
    out: dict[str, Any] = {"method": method, "aborted": None}
    try:
        T_W_T = ep.vision(views)
        if method == "vision":
            ep.straight_approach(T_W_T)
        elif method.startswith("vision+force") and method != "vision+force+tactile":
            ep.move("approach", T_W_T @ se3.make(p=[0.0, 0.0, -ep.s.pre_contact_offset]))
            f_W = force_contact(ep)
            if method == "vision+force" and f_W is not None:  # the surface pushes the tool along its normal
                T_ref = align_reference_to_contact(ep.rig.arm.pose(), f_W / np.linalg.norm(f_W))
                ep.move("approach", T_ref @ se3.make(p=[0.0, 0.0, -ep.s.pre_contact_offset]))
                force_contact(ep)
        else:
            ep.tactile_adjustment(T_W_T)
        touching = ep.touching()
        out.update(one_finger=len(touching) >= 1, two_finger=len(touching) == 2)
    except Abort as exc:
        out.update(one_finger=False, two_finger=False, aborted={"phase": exc.phase, "reason": exc.reason})
    return out
