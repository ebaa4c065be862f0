"""Tactile counting (paper Sec. IV-C): count sheets by tracking their edges over the tip.

Detected edges are tracked from frame to frame; when a track's centre crosses a line in
the image (the edge has been rolled past that point) its sheet is "held" and counted.
Each track counts once, so duplicate detections of one edge and frames where the
detector missed it do not change the count.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotipbot.exceptions import InvalidInputError
from rotipbot.geometry.checks import finite_array


@dataclass
class _Track:
    centre: NDArray[np.float64]
    last_frame: int
    start_progress: float
    held: bool = False


@dataclass
class EdgeCounter:
    """``direction``: image direction in which edges move while feeding; ``threshold``: the
    position along it (pixels, measured from ``origin``) at which an edge counts as held."""

    direction: tuple[float, float] = (1.0, 0.0)
    origin: tuple[float, float] = (319.5, 239.5)
    threshold: float = 0.0
    match_px: float = 45.0  # how far an edge may move between frames and stay the same edge
    max_missed: int = 4  # frames a track survives without a detection
    count: int = 0
    frame: int = -1
    tracks: list[_Track] = field(default_factory=list)

    def __post_init__(self) -> None:
        d = finite_array(self.direction, "direction", (2,))
        if np.linalg.norm(d) < 1e-9:
            raise InvalidInputError("direction must be non-zero")
        self._d = d / np.linalg.norm(d)
        self._o = finite_array(self.origin, "origin", (2,))

    def _progress(self, c: NDArray[np.float64]) -> float:
        return float((c - self._o) @ self._d)

    def update(self, centres: ArrayLike) -> int:
        """Feed one frame's detected edge centres (N x 2 pixels, N may be 0); returns the count."""
        c = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
        if not np.all(np.isfinite(c)):
            raise InvalidInputError("edge centres contain NaN or inf")
        self.frame += 1
        c = _merge_duplicates(c, self.match_px / 3)
        free = list(range(len(c)))
        # greedy nearest matching, closest pairs first
        pairs = sorted(((np.linalg.norm(t.centre - c[j]), i, j) for i, t in enumerate(self.tracks) for j in free), key=lambda p: p[0])
        used_t, used_d = set(), set()
        for dist, i, j in pairs:
            if dist > self.match_px or i in used_t or j in used_d:
                continue
            used_t.add(i)
            used_d.add(j)
            self.tracks[i].centre, self.tracks[i].last_frame = c[j], self.frame
        for j in free:
            if j not in used_d:
                self.tracks.append(_Track(c[j], self.frame, self._progress(c[j])))
        for t in self.tracks:
            if not t.held and t.last_frame == self.frame and t.start_progress < self.threshold <= self._progress(t.centre):
                t.held = True
                self.count += 1
        self.tracks = [t for t in self.tracks if self.frame - t.last_frame <= self.max_missed]
        return self.count

    def reached(self, target: int) -> bool:
        return self.count >= target


def _merge_duplicates(c: NDArray[np.float64], radius: float) -> NDArray[np.float64]:
    """Average detections closer than ``radius``: one edge boxed twice is still one edge."""
    out: list[NDArray[np.float64]] = []
    members: list[list[NDArray[np.float64]]] = []
    for p in c:
        for k, q in enumerate(out):
            if np.linalg.norm(p - q) < radius:
                members[k].append(p)
                out[k] = np.mean(members[k], axis=0)
                break
        else:
            out.append(p)
            members.append([p])
    return np.array(out).reshape(-1, 2)
