"""Oracle perception: the simulator's ground truth behind each tactile frame, read through
the sensors' side channel. It is the upper bound of what any perception can give the
strategy, not something a real robot has; benches report it beside the learned one."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from rotipbot.hardware.interfaces import TactileFrame
from rotipbot.perception.pipeline import TactilePerception
from rotipbot.sim.devices import SimTactileSensor, TactileTruth
from rotipbot.tactile.render import sheet_boxes


class OraclePerception:
    """Contact wherever the membrane is indented; edges where the sheet ids under the tip
    change (a perfect detector that never loses an edge inside the contact)."""

    name = "oracle"
    loses_edges = False

    def __init__(self, sensors: dict[str, SimTactileSensor]) -> None:
        self.sensors = sensors

    def _truth(self, frame: TactileFrame) -> TactileTruth:
        for s in self.sensors.values():
            try:
                return s.truth(frame)
            except KeyError:
                continue
        raise KeyError("the oracle sees only recent frames of its own simulated sensors")

    def _full(self, a: NDArray, shape: tuple[int, int]) -> NDArray:
        return cv2.resize(a, (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST)

    def contact(self, frame: TactileFrame) -> NDArray[np.bool_]:
        t = self._truth(frame)
        return self._full((t.depth > 1e-5).astype(np.uint8), frame.image.shape[:2]).astype(bool)

    def edges(self, frame: TactileFrame, contact: NDArray[np.bool_]) -> NDArray[np.float64]:
        t = self._truth(frame)
        ids = self._full(t.object_id, frame.image.shape[:2])
        boxes = sheet_boxes(ids, contact)
        return np.array([((b.x0 + b.x1) / 2, (b.y0 + b.y1) / 2) for b in boxes], np.float64).reshape(-1, 2)


class MixedPerception:
    """One perception's contact with another's edges: in the loop, this tells a failing
    segmenter from a failing edge detector."""

    def __init__(self, contact: TactilePerception, edges: TactilePerception) -> None:
        self._contact, self._edges = contact, edges
        self.name = f"{contact.name} contact + {edges.name} edges"
        self.loses_edges = edges.loses_edges

    def contact(self, frame: TactileFrame) -> NDArray[np.bool_]:
        return self._contact.contact(frame)

    def edges(self, frame: TactileFrame, contact: NDArray[np.bool_]) -> NDArray[np.float64]:
        return self._edges.edges(frame, contact)
