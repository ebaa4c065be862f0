"""What the strategy needs from a tactile frame, as one component it is given.

A :class:`TactilePerception` turns one RoTip frame into its contact mask and the centres
of the sheet edges it sees. The default is the shipped learned pipeline (one network
segments the contact and the sheets' ends against the sensor's no-contact frame); the
simulator adds an oracle with the same interface, as the upper bound.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from functools import cache
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from rotipbot.exceptions import ImplausibleFrameError, InvalidInputError
from rotipbot.hardware.interfaces import TactileFrame
from rotipbot.perception.edges import OnnxEdgeDetector, edge_centres
from rotipbot.perception.learned import (
    ModelNotFoundError,
    OnnxSegmenter,
    read_card,
    shipped_model,
)
from rotipbot.perception.window import contact_centre


@runtime_checkable
class TactilePerception(Protocol):
    """``name``: shown in results; ``loses_edges``: whether the edge detector may miss an
    edge for a few frames inside the contact (the counter then re-finds tracks ahead)."""

    name: str
    loses_edges: bool

    def contact(self, frame: TactileFrame) -> NDArray[np.bool_]:
        """Contact mask at the image's resolution; raises ImplausibleFrameError for a frame
        that no touching or free tip gives."""
        ...

    def edges(self, frame: TactileFrame, contact: NDArray[np.bool_]) -> NDArray[np.float64]:
        """N x 2 pixel centres (u, v) of the sheet edges and corners in the contact."""
        ...


@runtime_checkable
class ScoresEdges(Protocol):
    """A perception whose edge finder scores each edge, so a threshold can be chosen later."""

    def scored_edges(
        self, frame: TactileFrame, contact: NDArray[np.bool_], conf: float | None = None
    ) -> NDArray[np.float64]:
        """N x 3: (u, v, score) of the edges scored at least ``conf`` (None: its own threshold)."""
        ...


@cache
def _second_thread() -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=1, thread_name_prefix="rotipbot-tip")


def _mask_or_error(
    perception: TactilePerception, frame: TactileFrame
) -> NDArray[np.bool_] | ImplausibleFrameError:
    try:
        return perception.contact(frame)
    except ImplausibleFrameError as exc:
        return exc


def perceive_tips(
    perception: TactilePerception, frames: Mapping[str, TactileFrame], edges_of: str | None = None
) -> tuple[dict[str, NDArray[np.bool_] | ImplausibleFrameError], NDArray[np.float64] | None]:
    """Each tip's contact mask (or the :class:`ImplausibleFrameError` its frame raised) and
    the sheet ends in ``edges_of``'s frame (None when that tip is not among ``frames`` or
    its frame is implausible). That tip's frame is segmented and searched on this thread
    while the others are segmented on a second one: on 2 cores two small ONNX models side
    by side finish a pair of frames sooner than one after the other (onnxruntime's two
    intra-op threads speed one model up by only about 1.4x), and each result is what the
    call alone gives."""
    first = edges_of if edges_of in frames else next(iter(frames), None)
    others: dict[str, Future[NDArray[np.bool_] | ImplausibleFrameError]] = {
        n: _second_thread().submit(_mask_or_error, perception, f) for n, f in frames.items() if n != first
    }
    masks: dict[str, NDArray[np.bool_] | ImplausibleFrameError] = {}
    centres = None
    if first is not None:
        masks[first] = mask = _mask_or_error(perception, frames[first])
        if first == edges_of and not isinstance(mask, ImplausibleFrameError):
            centres = perception.edges(frames[first], mask)
    masks.update({n: f.result() for n, f in others.items()})
    return {n: masks[n] for n in frames}, centres


MAX_CONTACT_SHARE = 0.5  # of the image: a RoTip's contact patch is far smaller
MAX_MEDIAN_CHANGE = 0.25  # median relative change against the reference: most of the membrane does not touch


def plausibility(
    image: NDArray[np.uint8], reference: NDArray[np.uint8] | None, contact: NDArray[np.bool_]
) -> str | None:
    """Why a frame and its segmented contact are unlike a tactile frame, or None."""
    share = float(contact.mean())
    if share > MAX_CONTACT_SHARE:
        return (
            f"contact segmented over {share:.0%} of the image (at most {MAX_CONTACT_SHARE:.0%} is plausible)"
        )
    if reference is not None:
        a, r = image[::8, ::8].astype(np.float32), reference[::8, ::8].astype(np.float32)
        change = float(np.median(np.abs(a - r) / (r + 16.0)))
        if change > MAX_MEDIAN_CHANGE:
            return (
                f"the frame differs from the sensor's no-contact frame almost everywhere (median change "
                f"{change:.0%}): lighting, exposure or the reference is wrong"
            )
    return None


def _segments_ends(card: dict[str, object]) -> bool:
    """Whether a model card is a segmenter's that marks sheet ends (a YOLO detector's card
    lists an ``edge`` class too, but boxes it)."""
    classes = card.get("classes")
    return "input_hw" in card and isinstance(classes, list) and "edge" in classes


class LearnedPerception:
    """The shipped (or given) ONNX models, run with onnxruntime on the frame and its
    no-contact reference: a contact segmenter on both tips' frames, and on the active tip's
    a finder of the sheets' ends.

    ``edges``: a segmenter with a sheet-end channel (its card lists ``edge``; a second pass
    on the active tip's frames, on the whole frame or on a window around the contact) or a
    YOLO11 detector (``.onnx``); by default the contact segmenter itself when it has that
    channel (one pass per frame), else the shipped detector. ``edge_conf``: the score a YOLO
    detector's sheet ends must reach (None: the detector's default)."""

    name = "learned"
    loses_edges = True

    def __init__(
        self,
        segmenter: str | os.PathLike[str] | None = None,
        edges: str | os.PathLike[str] | None = None,
        edge_conf: float | None = None,
    ) -> None:
        seg = segmenter if segmenter is not None else shipped_model()
        if seg is None:
            raise ModelNotFoundError(
                "no contact-segmentation model shipped: create one with `rotipbot train segmentation`"
            )
        self.segmenter = OnnxSegmenter(seg)
        if self.segmenter.crop is not None:
            raise ModelNotFoundError(
                f"{seg} looks at a window around the contact, so it cannot find the contact itself: "
                "give it as the sheet-end finder (edges=...) behind a whole-frame segmenter"
            )
        self.ends: OnnxSegmenter | None = None
        self.detector: OnnxEdgeDetector | None = None
        if edges is None:
            if self.segmenter.finds_edges:
                self.ends = self.segmenter
            else:
                self.detector = OnnxEdgeDetector(conf=edge_conf)
        elif _segments_ends(read_card(Path(edges).with_suffix(".json"))):
            self.ends = OnnxSegmenter(edges)
        else:
            self.detector = OnnxEdgeDetector(edges, conf=edge_conf)
        if edge_conf is not None and self.detector is None:
            raise InvalidInputError(
                f"edge_conf is a YOLO detector's score threshold; {self.ends.name if self.ends else edges} "
                "is a segmenter with a fixed edge threshold"
            )
        if self.ends is self.segmenter:
            self.finder = f"{self.segmenter.name}, contact and ends in one pass"
        elif self.ends is not None:
            self.finder = f"{self.ends.name}, a second pass behind the contact segmenter"
        else:
            name = Path(edges).name if edges is not None else "the shipped edges.onnx"
            self.finder = f"YOLO11n ({name}) behind the contact segmenter"
        self._recent: list[tuple[NDArray[np.uint8], NDArray[np.float32] | None]] = []  # both tips' frames
        self._lock = threading.Lock()  # the tips' frames may be segmented on two threads (perceive_tips)

    def contact(self, frame: TactileFrame) -> NDArray[np.bool_]:
        """The segmented contact; :class:`ImplausibleFrameError` for a frame unlike a tactile one."""
        mask, ends = self.segmenter.predict(frame.image, frame.reference)
        with self._lock:
            self._recent = [*self._recent[-3:], (frame.image, ends)]
        why = plausibility(frame.image, frame.reference, mask)
        if why is not None:
            raise ImplausibleFrameError(why)
        return mask

    def edges(self, frame: TactileFrame, contact: NDArray[np.bool_]) -> NDArray[np.float64]:
        return self.scored_edges(frame, contact)[:, :2]

    def scored_edges(
        self, frame: TactileFrame, contact: NDArray[np.bool_], conf: float | None = None
    ) -> NDArray[np.float64]:
        """N x 3: each sheet end's centre (u, v) and the detector's score, down to ``conf``
        (None: the detector's own threshold), so that a recording made at a low ``conf``
        can be replayed at any higher one. A segmenter's ends score 1: its threshold is fixed."""
        if self.detector is not None:
            dets = self.detector(frame.image, contact_centre(contact), conf=conf, reference=frame.reference)
            return np.array([(*d.centre, d.score) for d in dets], np.float64).reshape(-1, 3)
        assert self.ends is not None
        prob = None
        if self.ends is self.segmenter:  # the pass that segmented this frame marked its ends too
            with self._lock:
                prob = next((p for im, p in self._recent if im is frame.image), None)
        if prob is None:
            prob = self.ends.predict(frame.image, frame.reference, contact_centre(contact))[1]
            assert prob is not None
        c = edge_centres(prob, contact, float(self.ends.card["edge_threshold"]))
        return np.column_stack([c, np.ones(len(c))])


class ShadowPerception:
    """Decides with ``primary`` while ``shadow`` runs on the same active-tip frames, its
    edge centres kept per frame timestamp (``shadowed``): a new perception is measured on
    the frames of episodes it does not steer, so that any counter can be replayed on what
    it saw at every sheet, not only up to where it would have stopped the feed."""

    def __init__(
        self, primary: TactilePerception, shadow: TactilePerception, score_floor: float | None = None
    ) -> None:
        """``score_floor``: for a shadow that scores its edges (``scored_edges``), keep every
        edge down to this score, as N x 3 rows (u, v, score)."""
        self.primary, self.shadow, self.score_floor = primary, shadow, score_floor
        self._scorer = shadow if score_floor is not None and isinstance(shadow, ScoresEdges) else None
        self.name = f"{primary.name} (shadowed by {shadow.name})"
        self.loses_edges = primary.loses_edges
        self.shadowed: dict[float, NDArray[np.float64]] = {}

    def contact(self, frame: TactileFrame) -> NDArray[np.bool_]:
        return self.primary.contact(frame)

    def edges(self, frame: TactileFrame, contact: NDArray[np.bool_]) -> NDArray[np.float64]:
        try:
            mask = self.shadow.contact(frame)
            if self._scorer is not None:
                found = self._scorer.scored_edges(frame, mask, self.score_floor)
            else:
                found = self.shadow.edges(frame, mask)
        except ImplausibleFrameError:  # the shadow would have aborted here: it saw nothing
            found = np.zeros((0, 2 if self._scorer is None else 3))
        self.shadowed[frame.timestamp] = found
        return self.primary.edges(frame, contact)
