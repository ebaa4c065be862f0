"""What the strategy needs from a tactile frame, as one component it is given.

A :class:`TactilePerception` turns one RoTip frame into its contact mask and the centres
of the sheet edges it sees. The default is the shipped learned pipeline (contact
segmentation against the sensor's no-contact frame, then YOLO11 in a window around the
contact); the simulator adds an oracle with the same interface, as the upper bound.
"""

from __future__ import annotations

import os
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from rotipbot.hardware.interfaces import TactileFrame
from rotipbot.perception.edges import OnnxEdgeDetector, contact_centre
from rotipbot.perception.learned import ModelNotFoundError, OnnxSegmenter, shipped_model


@runtime_checkable
class TactilePerception(Protocol):
    """``name``: shown in results; ``loses_edges``: whether the edge detector may miss an
    edge for a few frames inside the contact (the counter then re-finds tracks ahead)."""

    name: str
    loses_edges: bool

    def contact(self, frame: TactileFrame) -> NDArray[np.bool_]:
        """Contact mask at the image's resolution."""
        ...

    def edges(self, frame: TactileFrame, contact: NDArray[np.bool_]) -> NDArray[np.float64]:
        """N x 2 pixel centres (u, v) of the sheet edges and corners in the contact."""
        ...


class LearnedPerception:
    """The shipped (or given) ONNX models, run with onnxruntime on the frame (and, for a
    reference-conditioned segmenter, the frame's no-contact reference)."""

    name = "learned"
    loses_edges = True

    def __init__(self, segmenter: str | os.PathLike[str] | None = None, detector: str | os.PathLike[str] | None = None) -> None:
        seg = segmenter if segmenter is not None else shipped_model()
        if seg is None:
            raise ModelNotFoundError("no contact-segmentation model shipped: create one with `rotipbot train segmentation`")
        self.segmenter = OnnxSegmenter(seg)
        self.detector = OnnxEdgeDetector(detector)

    def contact(self, frame: TactileFrame) -> NDArray[np.bool_]:
        return self.segmenter(frame.image, frame.reference)

    def edges(self, frame: TactileFrame, contact: NDArray[np.bool_]) -> NDArray[np.float64]:
        dets = self.detector(frame.image, contact_centre(contact))
        return np.array([d.centre for d in dets], np.float64).reshape(-1, 2)
