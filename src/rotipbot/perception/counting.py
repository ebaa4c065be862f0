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
from rotipbot.geometry import align, rotation_about
from rotipbot.geometry.checks import finite_array, unit_vector
from rotipbot.sensor.model import RoTipModel

COAST = 3  # frames: how far a lost track is extrapolated, and how long a held edge vouches for its fragments


@dataclass
class _Track:
    centre: NDArray[np.float64]  # where the edge was last seen
    last_frame: int
    start_progress: float
    velocity: float  # along the feed, per frame
    held: bool = False
    hits: int = 1  # frames in which the edge was detected
    first_frame: int = 0
    leapt: bool = False  # its last detection lay further ahead than the tip could have fed it


@dataclass
class EdgeCounter:
    """``direction``: the direction in which edges move while feeding; ``threshold``: the
    position along it (measured from ``origin``) at which an edge counts as held; ``step``:
    how far a new edge is expected to move per frame (the tip's surface speed); each track
    then learns its own speed (a resting edge stops), so tracks follow fast feeding. Units are the caller's: image pixels, or metres on the tip
    (``along_feed``)."""

    direction: tuple[float, float] = (1.0, 0.0)
    origin: tuple[float, float] = (319.5, 239.5)
    threshold: float = 0.0
    match_px: float = 45.0  # how far an edge may move between frames and stay the same edge
    merge_px: float = 15.0  # detections closer than this are one edge boxed twice
    max_missed: int = 4  # frames a track survives without a detection
    back_px: float = np.inf  # how far an edge may seem to move backwards (box jitter)
    same_edge: float = 0.0  # a track crossing this close to a held one belongs to its sheet
    step: float = 0.0
    refind: bool = True  # a lost track may be found again ahead (for detectors with blind zones)
    coast_hits: int = 0  # a track seen this often counts when it rolls past the line unseen (0: never)
    coast_travel: float = 0.0  # ... if it was also seen to travel this far (a flicker near the line does not)
    coast_margin: float = 0.0  # ... once carried this far past the line (edges slow down unseen)
    coast_leap: float = np.inf  # ... unless it last leapt ahead more steps per frame (a false box)
    min_run: float = -np.inf  # a counted edge was first seen at least this far before the line
    tentative_missed: int | None = None  # frames a track seen only once survives (None: max_missed)
    min_hits: int = 1  # a track counts once it has been detected this often
    min_density: float = 0.0  # ... and in this share of the frames from its first detection to its last
    carried_travel: float = 0.0  # feed over which a held edge lost near the line vouches for tracks onto it
    stop_margin: float = 0.0  # how far to feed on after the count reaches the target (see feed_counter)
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
        c = _merge_duplicates(c, self.merge_px)
        # extrapolate a few frames at most: a stale track must not drift onto another edge
        predicted = [
            t.centre + t.velocity * min(self.frame - t.last_frame, COAST) * self._d for t in self.tracks
        ]
        free = list(range(len(c)))
        # greedy nearest matching, closest pairs first
        # fed edges move forward or rest: a detection behind a track's last position is another edge
        pairs = sorted(
            (
                (np.linalg.norm(predicted[i] - c[j]), i, j)
                for i, t in enumerate(self.tracks)
                for j in free
                if self._reachable(t, c[j], predicted[i])
            ),
            key=lambda p: p[0],
        )
        used_t, used_d = set(), set()
        for _dist, i, j in pairs:
            if i in used_t or j in used_d:
                continue
            used_t.add(i)
            used_d.add(j)
            t = self.tracks[i]
            seen = (self._progress(c[j]) - self._progress(t.centre)) / (self.frame - t.last_frame)
            # fed edges move forward or rest, and no faster than the tip's surface drives them
            t.leapt = self.step > 0 and seen > self.coast_leap * self.step
            t.velocity = float(
                np.clip(0.5 * (t.velocity + seen), 0.0, 2 * self.step if self.step > 0 else np.inf)
            )
            t.centre, t.last_frame = c[j], self.frame
            t.hits += 1
        for j in free:
            if j not in used_d:
                self.tracks.append(
                    _Track(c[j], self.frame, self._progress(c[j]), self.step, first_frame=self.frame)
                )
        for t in self.tracks:
            gap = self.frame - t.last_frame
            seen = gap == 0 or (
                self.coast_hits > 0
                and t.hits >= self.coast_hits
                and not t.leapt
                and self._progress(t.centre) - t.start_progress >= self.coast_travel
            )
            if (
                not t.held
                and seen
                and t.hits >= self.min_hits
                and t.hits >= self.min_density * (t.last_frame - t.first_frame + 1)
                and t.start_progress
                < self.threshold
                <= self._carried(t) - (self.coast_margin if gap else 0.0)
            ):
                t.held = True
                if t.start_progress > self.threshold - self.min_run:
                    continue  # it popped up next to the line: edges roll in from the back of the contact
                # a fragment of an edge held now or a few frames ago (its boxes split) is not a
                # new sheet; nor is a second track onto an edge lost near the line and carried on
                self.count += not any(
                    u.held
                    and u is not t
                    and (
                        self.frame - u.last_frame <= COAST
                        and abs(self._progress(u.centre) - self._progress(t.centre)) < self.same_edge
                        or 0 < (self.frame - u.last_frame) * self.step <= self.carried_travel
                        and self._progress(u.centre) < self.threshold + self.same_edge
                        and self._progress(u.centre) - self.same_edge
                        < self._progress(t.centre)
                        < self._carried(u) + self.same_edge
                    )
                    for u in self.tracks
                )
        once = self.max_missed if self.tentative_missed is None else self.tentative_missed
        self.tracks = [
            t for t in self.tracks if self.frame - t.last_frame <= (self.max_missed if t.hits > 1 else once)
        ]
        return self.count

    def _carried(self, t: _Track) -> float:
        """Where a lost edge would be along the feed now, carried on at its own speed since it
        was last seen (an edge that slowed unseen lies between the two)."""
        return self._progress(t.centre) + t.velocity * (self.frame - t.last_frame)

    def _reachable(self, t: _Track, c: NDArray[np.float64], predicted: NDArray[np.float64]) -> bool:
        """Could ``t``'s edge be at ``c`` now? Near where it was predicted; or, after missed
        frames, anywhere ahead that the tip could have rolled it to meanwhile (the detector
        tends to lose an edge for several frames in one part of the contact, and an edge
        found again past the threshold must still count). Never far behind: fed edges move
        forward or rest."""
        along = self._progress(c) - self._progress(t.centre)
        if along < -self.back_px:
            return False
        if np.linalg.norm(predicted - c) <= self.match_px:
            return True
        gap = self.frame - t.last_frame
        across = np.linalg.norm((c - t.centre) - along * self._d)
        return bool(
            self.refind
            and gap > 1
            and self.step > 0
            and across <= self.match_px
            and 0 <= along <= self.match_px + 2 * self.step * gap
        )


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


HELD_PAST_AXIS = (
    0.0015  # m an edge must be past the active tip's axis to count as held: a box leads the edge itself
)
FEED_MERGE_M = 0.0025  # m: one sheet's boxes lie within this; two ends closer are one edge to the counter


def feed_counter(step: float, refind: bool = True, threshold: float = HELD_PAST_AXIS) -> EdgeCounter:
    """A counter for edge positions along the feed in metres from the active tip's axis
    (``along_feed``; 1-D: b = 0), tuned on rendered feedings: one sheet's boxes lie within
    2.5 mm, sheets are fed one at a time. ``step``: metres fed per frame. ``refind=False``
    for a detector that never loses an edge inside the contact (the simulator's oracle),
    where re-finding could only join two sheets' edges. A detector that does lose edges
    (``refind``) tends to lose them for good over the last millimetres before the line,
    where the tip presses hardest: there an edge seen twice and seen to travel 1 mm (a
    flicker near the line does not) is carried on at its own speed for up to 20 frames and
    counts when it is 2 mm past the line unseen (fed edges slow down, and one counted as
    soon as its carried position reaches the line is counted before its sheet is in),
    unless its last detection lay more than 4 steps per frame ahead of the one before (no
    fed edge moves that fast: a false box, and the track's speed is then no edge's).
    Such a detector also flickers: a track seen once lives only two frames, so that a
    flicker ahead of an edge does not take over the edge's detections when it arrives, and
    an edge counts only once detected in 3 frames, and in at least half the frames from its
    first detection to its last (false boxes line up across the line by chance: on recorded
    feedings most false counts were tracks seen 2 or 3 times over 8-24 frames, while a sheet
    end rolling over the tip is seen in most frames). A track that crosses the line between
    where a held edge lost near the line was last seen and where it has been carried to
    since, while the tip feeds 6 mm (10 frames at 90 deg/s, 3 at 270: the next sheet's end
    arrives after the same travel, in fewer frames), is a second track onto that edge (one
    false box can pull a track ahead of its edge, which then starts a track of its own), not
    a new sheet; an edge lost far past the line is not vouched for, because there the next
    sheet's end appears.
    A track's edge may seem to move back by up to 1.5 mm (``back_px``): an end resting near
    the line backs off by about 0.5 mm as the stack settles (the oracle's ends on recorded
    feedings), its boxes jitter by about as much again, and a held edge refused its own
    detection there leaps onto a false box ahead while the detection starts a second track
    that counts the same sheet again; a detection further behind is another edge.
    Edges need not roll in from the back of the contact (``min_run``): the next sheet's end
    can appear next to the line as the sheet above it uncovers it. Such a counter's count
    can lead its sheet (an edge carried unseen at its last speed, boxes that trail the true
    end), so a feed stopped on it goes on for 2.5 mm more (``stop_margin``), a tenth of the
    travel between two sheets at 90 deg/s; the oracle's counter stops at once. The rules
    were chosen on recorded feedings (``bench count-replay``; ``bench perception``
    measures them in the loop)."""
    return EdgeCounter(
        direction=(1.0, 0.0),
        origin=(0.0, 0.0),
        threshold=threshold,
        match_px=0.003,
        merge_px=FEED_MERGE_M,
        max_missed=20 if refind else 10,
        same_edge=0.0035,
        back_px=0.0015,
        step=step,
        refind=refind,
        coast_hits=2 if refind else 0,
        coast_travel=0.001,
        coast_margin=0.002,
        coast_leap=4.0 if refind else np.inf,
        tentative_missed=2 if refind else None,
        min_hits=3 if refind else 1,
        min_density=0.5 if refind else 0.0,
        carried_travel=0.006 if refind else 0.0,
        stop_margin=0.0025 if refind else 0.0,
    )


def along_feed(model: RoTipModel, pixels: ArrayLike, feed_dir_C: ArrayLike) -> NDArray[np.float64]:
    """Detected edges' pixels -> (N, 2) counter coordinates: metres along the feed from the
    tip's spin axis (where the membrane point seen at each pixel lies), and 0.

    The one pixel -> feed mapping of the project. ``feed_dir_C``: the direction in which
    fed sheets move, in the camera frame of the frame the pixels come from (the camera spins
    with the tip, so this direction turns in the image as the tip rolls). Pixels that see
    no membrane are dropped.
    """
    px = np.asarray(pixels, np.float64).reshape(-1, 2)
    if not len(px):
        return np.zeros((0, 2))
    d = unit_vector(feed_dir_C, "feed_dir_C")
    bp = model.backproject(px)
    p = bp.points[bp.valid] - model.membrane.centre
    return np.column_stack([p @ d, np.zeros(len(p))])


def feed_direction_C(normal_C: ArrayLike, spin: float) -> NDArray[np.float64]:
    """The feed direction in the spun camera frame of a tip pressed on a plane with normal
    ``normal_C`` (unspun camera frame) and rolling it along that plane's a-axis."""
    R = align(np.array([0.0, 0.0, 1.0]), unit_vector(normal_C, "normal_C"))
    return rotation_about("z", -spin) @ R[:, 0]
