import numpy as np
import pytest

from rotipbot.perception.edges import (
    CROP,
    ContactEdgeDetector,
    OnnxEdgeDetector,
    decode,
    letterbox,
    shipped_detector,
)
from rotipbot.perception.learned import ModelNotFoundError, OnnxSegmenter, shipped_model


def test_decode_maps_a_window_detection_back_to_the_image():
    """A box at (100, 60) in a window whose corner is (250, 170) lies at (350, 230)."""
    win = np.zeros((CROP, CROP, 3), np.uint8)
    _, r, pad = letterbox(win, CROP)
    raw = np.zeros((1, 6, 3), np.float32)
    raw[0, :4, 0] = [100 * r + pad[0], 60 * r + pad[1], 20 * r, 10 * r]
    raw[0, 5, 0] = 0.9  # class 1 (corner)
    (d,) = decode(raw, r, (pad[0] - 250 * r, pad[1] - 170 * r), conf=0.25, iou=0.6)
    assert (
        d.cls == 1
        and d.centre == pytest.approx((350.0, 230.0))
        and d.box[2] - d.box[0] == pytest.approx(20.0)
    )


def test_missing_detector_names_the_command(tmp_path):
    with pytest.raises(ModelNotFoundError, match="rotipbot train edges"):
        OnnxEdgeDetector(tmp_path / "none.onnx")


@pytest.mark.skipif(
    shipped_detector() is None or shipped_model() is None, reason="no shipped models in this checkout"
)
def test_shipped_detector_finds_corners_on_held_out_frames(model):
    """Floor: it finds at least half of the corners on frames it was not trained on (seed 77)."""
    from rotipbot.experiments.edges import iou_matrix
    from rotipbot.tactile import TactileRenderer, load_optics
    from rotipbot.tactile.datasets import edge_sequence

    rng = np.random.default_rng(77)
    renderer = TactileRenderer(model, load_optics())
    det = ContactEdgeDetector(OnnxEdgeDetector(), OnnxSegmenter(shipped_model()), renderer.reference(rng))
    hits = total = 0
    for speed in (90.0, 180.0):
        seq = edge_sequence(model, renderer, "plastic", speed, 6, rng)
        for img, boxes in zip(seq.images, seq.boxes):
            truth = np.array([[b.x0, b.y0, b.x1, b.y1] for b in boxes if b.label == "corner"], float).reshape(
                -1, 4
            )
            found = np.array([d.box for d in det(img)], float).reshape(-1, 4)
            total += len(truth)
            hits += int((iou_matrix(truth, found).max(axis=1, initial=0) >= 0.5).sum()) if len(found) else 0
    with pytest.raises(ValueError, match="centre"):
        det.detector(seq.images[0])  # a window detector needs to know where the contact is
    assert total > 5 and hits / total >= 0.5


def test_edge_centres_map_each_marked_stretch_to_sensor_pixels():
    """Two stretches of a 160x120 edge map, one inside the contact and one outside: one
    centre, at the stretch's middle in 640x480 pixels (4x)."""
    from rotipbot.perception.edges import edge_centres

    prob = np.zeros((120, 160), np.float32)
    prob[50:60, 40] = 0.9  # rows 50-59, column 40: middle (40.5, 55) -> (161.5, 219.5)
    prob[10, 140:150] = 0.9  # outside the contact
    prob[80, 80] = 0.3  # below the threshold
    contact = np.zeros((480, 640), bool)
    contact[150:400, 100:400] = True
    c = edge_centres(prob, contact, threshold=0.5)
    assert c.shape == (1, 2) and c[0] == pytest.approx((161.5, 219.5))
    assert edge_centres(prob, np.zeros_like(contact), 0.5).shape == (0, 2)


def test_the_perception_takes_each_kind_of_sheet_end_finder_for_what_it_is():
    """A YOLO detector's card lists an ``edge`` class too: it is still run as a detector, as
    by default behind a contact segmenter without an edge channel."""
    from rotipbot.perception.pipeline import LearnedPerception

    if shipped_detector() is None or shipped_model() is None:
        pytest.skip("this checkout ships no models")
    for p in (LearnedPerception(edges=shipped_detector()), LearnedPerception()):
        assert p.detector is not None and p.ends is None and "YOLO11n" in p.finder
        assert p.detector.conf == 0.25  # the detector's own threshold unless told
    tuned = LearnedPerception(edge_conf=0.4)
    assert tuned.detector is not None and tuned.detector.conf == 0.4


@pytest.mark.skipif(
    shipped_detector() is None or shipped_model() is None, reason="no shipped models in this checkout"
)
def test_scored_edges_are_the_edges_with_their_scores_and_a_lower_threshold_only_adds(model):
    """On rendered sheet ends: at its own threshold the perception's edges are the scored
    ones without their scores, every score reaches 0.25, and asking down to 0.05 keeps
    all of those and adds only lower-scored ones (NMS never lets a weaker box remove one)."""
    from rotipbot.hardware.interfaces import TactileFrame
    from rotipbot.perception.pipeline import LearnedPerception
    from rotipbot.tactile import TactileRenderer, load_optics
    from rotipbot.tactile.datasets import edge_sequence

    rng = np.random.default_rng(5)
    renderer = TactileRenderer(model, load_optics())
    ref = renderer.reference(rng)
    p = LearnedPerception()
    seq = edge_sequence(model, renderer, "printer", 90.0, 4, rng)
    seen = extra = 0
    for i, img in enumerate(seq.images):
        f = TactileFrame(img, i / 30, 0.0, np.eye(4), ref)
        contact = p.contact(f)
        own, low = p.scored_edges(f, contact), p.scored_edges(f, contact, conf=0.05)
        assert np.array_equal(p.edges(f, contact), own[:, :2]) and np.all(own[:, 2] >= 0.25)
        assert np.array_equal(low[low[:, 2] >= 0.25], own) and np.all(low[:, 2] >= 0.05)
        seen, extra = seen + len(own), extra + len(low) - len(own)
    assert seen > 0 and extra > 0


def test_relative_image_maps_the_change_against_the_reference_to_grey_levels():
    """No change is mid-grey; +0.5 of relative change (5 (I - R) / (R + 16)) is 25.5 levels
    brighter; changes beyond +-2.5 saturate."""
    from rotipbot.perception.learned import relative_image

    ref = np.full((4, 4, 3), 84, np.uint8)  # R + 16 = 100
    img = ref.copy()
    img[0] = 94  # +10 levels: 5 * 10 / 100 = 0.5
    img[1] = 255  # far beyond +2.5
    img[2] = 0  # -84: -4.2, beyond -2.5
    out = relative_image(img, ref)
    assert out.dtype == np.uint8 and out.shape == img.shape
    assert (out[3] == 128).all() and (out[0] == 153).all() and (out[1] == 255).all() and (out[2] == 0).all()


def _detector_with_card(tmp_path, **card):
    """The shipped detector's weights under a card changed by ``card``."""
    import json
    import shutil

    src = shipped_detector()
    shutil.copy(src, tmp_path / "det.onnx")
    (tmp_path / "det.json").write_text(
        json.dumps({**json.loads(src.with_suffix(".json").read_text()), **card})
    )
    return tmp_path / "det.onnx"


@pytest.mark.skipif(shipped_detector() is None, reason="no shipped detector in this checkout")
def test_a_relative_detector_sees_the_frame_against_its_reference(tmp_path):
    """A detector whose card says ``relative`` refuses a frame without the sensor's reference,
    and sees the same window as a detector fed the relative image itself: a frame equal to
    its reference is a flat grey window to it, whatever the frame shows."""
    from rotipbot.exceptions import InvalidInputError
    from rotipbot.perception.learned import relative_image

    rel = OnnxEdgeDetector(_detector_with_card(tmp_path, input_mode="relative"), conf=0.01)
    assert rel.needs_reference and not OnnxEdgeDetector().needs_reference
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    ref = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    with pytest.raises(InvalidInputError, match="reference"):
        rel(img, (320.0, 240.0))
    rgb = OnnxEdgeDetector(conf=0.01)
    assert rel(img, (320.0, 240.0), reference=ref) == rgb(relative_image(img, ref), (320.0, 240.0))
    assert rel(img, (320.0, 240.0), reference=img) == rgb(np.full_like(img, 128), (320.0, 240.0))
    with pytest.raises(InvalidInputError, match="unknown detector input"):
        OnnxEdgeDetector(_detector_with_card(tmp_path, input_mode="depth"))


def _train_tiny_detector(data, out, workdir):
    from rotipbot.perception.edges import train_edges

    return train_edges(data, out, epochs=1, imgsz=64, batch=4, workdir=workdir, warmup_epochs=0.0)


def test_a_detector_trained_on_relative_windows_needs_the_reference(model, tmp_path):
    """End to end in the train extra: a relative edge set -> one epoch of YOLO11n -> an ONNX
    detector whose card says what it saw, which then refuses frames without the reference."""
    from importlib.util import find_spec

    if find_spec("ultralytics") is None or find_spec("torch") is None:
        pytest.skip("needs the train extra (ultralytics, torch)")
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from rotipbot.exceptions import InvalidInputError
    from rotipbot.tactile import load_optics
    from rotipbot.tactile.datasets import EdgeSetConfig, write_edge_set

    cfg = EdgeSetConfig(materials=("printer",), sequences=2, frames_per_sequence=4, speeds_deg_s=(90.0,))
    write_edge_set(
        model, load_optics(), tmp_path / "data", EdgeSetConfig(**{**cfg.__dict__, "input_mode": "relative"})
    )
    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:  # torch apart from MuJoCo's EGL
        card = pool.submit(
            _train_tiny_detector, tmp_path / "data", tmp_path / "det.onnx", tmp_path / "run"
        ).result()
    assert card["input_mode"] == "relative" and card["warmup_epochs"] == 0.0
    det = OnnxEdgeDetector(tmp_path / "det.onnx")
    frame = np.zeros((480, 640, 3), np.uint8)
    with pytest.raises(InvalidInputError, match="reference"):
        det(frame, (320.0, 240.0))
    assert isinstance(det(frame, (320.0, 240.0), reference=frame), list)
