import numpy as np
import pytest

from rotipbot.experiments.edges import (
    average_precision,
    boundary_scores,
    count_sequence,
    detection_scores,
    iou_matrix,
)
from rotipbot.perception.edges import Detection
from rotipbot.tactile import TactileRenderer, load_optics
from rotipbot.tactile.datasets import feeding_sequence
from rotipbot.tactile.render import Box


def test_iou_of_known_boxes():
    a = np.array([[0, 0, 10, 10]], float)
    b = np.array([[0, 0, 10, 10], [5, 0, 15, 10], [20, 20, 30, 30]], float)
    assert np.allclose(iou_matrix(a, b), [[1.0, 50 / 150, 0.0]])


def test_average_precision_of_perfect_and_of_useless_ranking():
    assert average_precision(np.array([0.5, 1.0]), np.array([1.0, 1.0])) == pytest.approx(1.0)
    assert average_precision(np.array([0.0, 0.0]), np.array([0.0, 0.0])) == pytest.approx(0.0)


def _frames(shift):
    truth = (Box(100, 100, 140, 120, "edge"), Box(300, 200, 340, 240, "corner"))
    dets = [
        Detection((b.x0 + shift, b.y0, b.x1 + shift, b.y1), 0.9, 0 if b.label == "edge" else 1) for b in truth
    ]
    return [(dets, truth)] * 3


def test_detection_scores_against_exact_and_shifted_boxes():
    exact = detection_scores(_frames(0), conf=0.25)
    assert {k: exact[k] for k in ("recall", "ap50", "ap50_95")} == pytest.approx(
        {"recall": 1.0, "ap50": 1.0, "ap50_95": 1.0}
    )
    assert set(exact["classes"]) == {"edge (3)", "corner (3)"}
    shifted = detection_scores(_frames(8), conf=0.25)  # IoU 32/48 = 0.67 for the edge, 0.67 for the corner
    assert shifted["ap50"] == pytest.approx(1.0) and shifted["recall"] == pytest.approx(1.0)
    assert shifted["ap50_95"] == pytest.approx(0.4, abs=1e-6)  # hits at IoU 0.50 ... 0.65: 4 of 10 thresholds
    assert detection_scores([([], f[1]) for f in _frames(0)], conf=0.25)["recall"] == 0.0


def test_boundary_scores_ignore_which_kind_a_box_was_called():
    swapped = [([Detection(d.box, d.score, 1 - d.cls) for d in dets], truth) for dets, truth in _frames(0)]
    assert detection_scores(swapped, conf=0.25)["ap50"] == pytest.approx(0.0)
    assert boundary_scores(swapped, conf=0.25) == pytest.approx({"recall": 1.0, "ap50": 1.0, "ap50_95": 1.0})


@pytest.mark.parametrize("material, speed", [("printer", 90.0), ("plastic", 270.0)])
def test_counter_counts_complete_feedings_from_true_boxes(model, material, speed):
    """With the renderer's own boxes as detections the counting pipeline (pixels -> tip frame,
    tracking, threshold) must count every fed sheet exactly, at the paper's speed and 3x."""
    rng = np.random.default_rng(11)
    renderer = TactileRenderer(model, load_optics())
    for n in (1, 2, 4):
        seq = feeding_sequence(model, renderer, material, speed, n, rng)
        centres = [[((b.x0 + b.x1) / 2, (b.y0 + b.y1) / 2) for b in boxes] for boxes in seq.boxes]
        assert count_sequence(model, seq, centres) == n
