from concurrent.futures import ProcessPoolExecutor
from importlib.util import find_spec
from multiprocessing import get_context

import cv2
import numpy as np
import pytest

from rotipbot.exceptions import InvalidInputError
from rotipbot.perception.learned import (
    ModelNotFoundError,
    OnnxSegmenter,
    miou,
    mix_colours,
    shipped_model,
    shrink,
)
from rotipbot.sensor.synthetic import plane_press_mask
from rotipbot.tactile import TactileRenderer, load_optics, scenes


def test_miou_against_hand_values():
    truth = np.zeros((4, 4), bool)
    truth[:2] = True
    pred = np.zeros((4, 4), bool)
    pred[:1] = True
    # contact IoU 4/8, background IoU 8/12
    assert miou(pred, truth) == pytest.approx((0.5 + 8 / 12) / 2)


def test_missing_model_names_the_command(tmp_path):
    with pytest.raises(ModelNotFoundError, match="rotipbot train segmentation"):
        OnnxSegmenter(tmp_path / "none.onnx")
    (tmp_path / "m.onnx").write_bytes(b"\x00")
    (tmp_path / "m.json").write_bytes(b"\xff\xfe{")
    with pytest.raises(ModelNotFoundError, match="m.json"):
        OnnxSegmenter(tmp_path / "m.onnx")


@pytest.mark.skipif(shipped_model() is None, reason="no shipped segmentation model in this checkout")
def test_shipped_model_segments_rendered_contacts(model, rng):
    seg = OnnxSegmenter(shipped_model())
    renderer = TactileRenderer(model, load_optics())
    scores = []
    for deg in (5.0, 25.0, 40.0):
        a = np.radians(deg)
        n = np.array([0.0, np.sin(a), -np.cos(a)])
        f = renderer.render(scenes.press(model, n, 0.0016, scenes.flat()).depth, rng=rng)
        scores.append(miou(seg(f.image, renderer.reference(rng)), plane_press_mask(model, n, 0.0016)))
    assert min(scores) > 0.9
    with pytest.raises(InvalidInputError, match="uint8"):
        seg(np.zeros((480, 640, 3), np.float32), renderer.reference(rng))
    with pytest.raises(InvalidInputError, match="no-contact frame"):
        seg(renderer.reference(rng), None)


@pytest.mark.skipif(shipped_model() is None, reason="no shipped segmentation model in this checkout")
@pytest.mark.parametrize("noise", [0.0, 0.5, 1.0])
def test_a_free_tip_is_never_contact_however_quiet_its_camera(model, noise):
    """A frame that is its own no-contact frame plus less noise than the renderer's (a
    real camera's, or a compressed recording's) has nothing touching it."""
    renderer = TactileRenderer(model, load_optics())
    free = renderer.render(np.zeros(model.image_shape, np.float32)).image  # no camera noise
    frame = np.clip(free + np.random.default_rng(0).normal(0, noise, free.shape), 0, 255).astype(np.uint8)
    assert OnnxSegmenter(shipped_model())(frame, free).sum() == 0


def _needs_training_extra() -> None:
    if find_spec("torch") is None or find_spec("segmentation_models_pytorch") is None:
        pytest.skip("needs the train extra (torch, segmentation-models-pytorch)")


def _train_then_finetune(tmp_path, data, ft_data, epochs: int, ft_epochs: int, **ft_options):
    """A tiny model (96x128) trained on ``data``, then fine-tuned from it on ``ft_data``; torch
    in a fresh process: it crashes in one that has already opened MuJoCo's EGL context."""
    from rotipbot.perception.learned import train_segmentation

    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
        rep = pool.submit(
            train_segmentation, data, tmp_path / "m.onnx", input_hw=(96, 128), epochs=epochs, batch_size=4
        ).result()
        ft = pool.submit(
            train_segmentation,
            ft_data,
            tmp_path / "ft.onnx",
            epochs=ft_epochs,
            init=tmp_path / "m.onnx",
            **ft_options,
        ).result()
    return rep, ft


def _flat_press(model):
    """A rendered flat press, its sensor's no-contact frame and the renderer."""
    renderer = TactileRenderer(model, load_optics())
    frame = renderer.render(
        scenes.press(model, [0.0, 0.0, -1.0], 0.0015, scenes.flat()).depth, rng=np.random.default_rng(0)
    ).image
    return frame, renderer.reference(np.random.default_rng(1)), renderer


def test_tiny_training_run_lowers_loss_and_exports(tmp_path, model):
    _needs_training_extra()
    from rotipbot.tactile.datasets import SegmentationSetConfig, write_segmentation_set

    write_segmentation_set(
        model,
        load_optics(),
        tmp_path / "data",
        SegmentationSetConfig(base_images=6, augmentations=2, scenes=(("flat", 1.0),)),
    )
    # fine-tuning with no steps gives back the model it started from
    rep, same = _train_then_finetune(tmp_path, tmp_path / "data", tmp_path / "data", epochs=4, ft_epochs=0)
    assert rep["losses"][-1] < rep["losses"][0]
    assert rep["onnx_max_abs_diff"] < 1e-3 and (tmp_path / "m.npz").is_file()
    assert same["init"]["batch_norm"] == "frozen" and same["input_hw"] == [96, 128]
    seg, ft = (
        OnnxSegmenter(tmp_path / "m.onnx"),
        OnnxSegmenter(tmp_path / "ft.onnx"),
    )  # onnxruntime loads them and agrees with the cards
    frame, ref, _ = _flat_press(model)
    assert seg.input_hw == [96, 128] and seg(frame, ref).shape == (480, 640)
    np.testing.assert_array_equal(seg(frame, ref), ft(frame, ref))


def test_tiny_training_with_edge_labels_adds_an_edge_channel(tmp_path, model):
    """Where a dataset labels sheet ends (``edges/``), the model gets a third output channel
    and a tuned threshold; fine-tuning it to look at a window around the contact keeps the
    channel and gives its ends on the frame's grid at the window's scale."""
    _needs_training_extra()
    import cv2

    from rotipbot.tactile.datasets import SegmentationSetConfig, write_segmentation_set

    cfg = SegmentationSetConfig(base_images=6, augmentations=2, scenes=(("flat", 1.0),))
    write_segmentation_set(model, load_optics(), tmp_path / "plain", cfg)
    write_segmentation_set(model, load_optics(), tmp_path / "edges", cfg)
    for split in ("train", "val"):
        (tmp_path / "edges" / split / "edges").mkdir()
        for p in (tmp_path / "edges" / split / "masks").glob("*.png"):
            band = np.zeros((480, 640), np.uint8)
            band[:, 300:306] = 255  # a straight "end" through every contact
            cv2.imwrite(str(p.parent.parent / "edges" / p.name), band & cv2.imread(str(p), 0))
    rep, ft = _train_then_finetune(
        tmp_path,
        [tmp_path / "plain", tmp_path / "edges"],
        tmp_path / "edges",
        epochs=2,
        ft_epochs=1,
        crop=192,
        input_hw=(96, 96),
    )
    n_edges = len(list((tmp_path / "edges" / "train" / "edges").glob("*.png")))
    assert rep["classes"] == ["background", "contact", "edge"] and rep["edge_labels"] == n_edges
    assert 0.0 < rep["edge_threshold"] < 1.0
    assert ft["classes"] == rep["classes"] and 0.0 < ft["edge_threshold"] < 1.0
    assert ft["crop"] == 192 and ft["input_hw"] == [96, 96]
    seg = OnnxSegmenter(tmp_path / "m.onnx")
    frame, ref, _ = _flat_press(model)
    mask, edges = seg.predict(frame, ref)
    assert seg.finds_edges and mask.shape == (480, 640) and edges.shape == (96, 128)
    assert np.all((edges >= 0) & (edges <= 1))
    # in the pipeline: one pass gives contact and ends; as the edge finder it runs a second pass
    from rotipbot.hardware.interfaces import TactileFrame
    from rotipbot.perception.pipeline import LearnedPerception

    one = LearnedPerception(tmp_path / "m.onnx")
    two = LearnedPerception(edges=tmp_path / "m.onnx")
    window = LearnedPerception(edges=tmp_path / "ft.onnx")
    assert one.ends is one.segmenter and one.detector is None
    assert two.ends is not two.segmenter and not two.segmenter.finds_edges
    f = TactileFrame(image=frame, timestamp=0.0, spin=0.0, T_E_C=np.eye(4), reference=ref)
    for p in (one, two, window):
        assert p.edges(f, p.contact(f)).shape[1] == 2
    win = OnnxSegmenter(tmp_path / "ft.onnx")
    with pytest.raises(InvalidInputError, match="window around the contact"):
        win.predict(frame, ref)
    _, ends = win.predict(frame, ref, centre=(100.0, 60.0))  # the window's corner is (4, -36)
    assert ends.shape == (240, 320) and np.all(ends[:, 98:] == 0) and np.all(ends[78:] == 0)
    assert np.all(ends[:78, 2:98] > 0)
    with pytest.raises(ModelNotFoundError, match="cannot find the contact itself"):
        LearnedPerception(tmp_path / "ft.onnx")


def test_a_shrunk_reference_is_reused_only_for_the_same_array(rng):
    """References are shrunk once per sensor, not per frame: the kept copy must be the
    one of that very array, never of another reference that happens to share a shape."""
    size = (160, 120)
    ref = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    fresh = cv2.resize(ref, size, interpolation=cv2.INTER_AREA).astype(np.float32)
    first = shrink(ref, size, reference=True)
    assert np.array_equal(first, fresh) and shrink(ref, size, reference=True) is first
    other = 255 - ref  # another sensor's reference
    assert np.array_equal(
        shrink(other, size, reference=True), cv2.resize(other, size, interpolation=cv2.INTER_AREA)
    )
    for k in range(20):  # many references later the first is still correct (recomputed or kept)
        shrink(np.full_like(ref, k), size, reference=True)
    assert np.array_equal(shrink(ref, size, reference=True), fresh)


def test_colour_mixing_scrambles_colours_keeps_magnitude_and_flips_targets_alike():
    rng = np.random.default_rng(3)
    n, h, w = 64, 12, 20
    y = np.zeros((n, h, w), np.float32)
    y[:, 2:5, 3:9] = 1.0  # an off-centre patch: every flip moves it
    direction = rng.standard_normal((n, 3)).astype(np.float32) * 0.5
    x = direction[:, :, None, None] * y[:, None]
    e = np.where(np.arange(n)[:, None, None] % 2 == 0, y, np.nan).astype(np.float32)
    xo, yo, eo = mix_colours(x, y, e, np.random.default_rng(0))
    norm_in = np.linalg.norm(direction, axis=1)
    norm_out = np.linalg.norm(xo, axis=1)
    # the change sits where the (flipped) target is, scaled by the gains' range only
    np.testing.assert_array_equal(norm_out > 0, yo > 0)
    ratio = norm_out.max(axis=(1, 2)) / norm_in
    assert ratio.min() >= 0.6 - 1e-5 and ratio.max() <= 1.4 + 1e-5
    flipped = np.array([not np.array_equal(a, b) for a, b in zip(yo, y)])
    assert 0.5 < flipped.mean() < 0.95  # 3 of 4 samples flipped at least one way
    np.testing.assert_array_equal(np.isnan(eo[:, 0, 0]), np.isnan(e[:, 0, 0]))
    np.testing.assert_array_equal(eo[::2], yo[::2])  # edges flipped with their sample
    # colours are scrambled: the mixed directions no longer point where the inputs did
    cos = np.einsum("nc,nc->n", xo.sum(axis=(2, 3)), direction) / (
        np.linalg.norm(xo.sum(axis=(2, 3)), axis=1) * norm_in
    )
    assert np.abs(cos).mean() < 0.8


def test_colour_mixed_training_records_its_augmentation_and_refuses_rgb(tmp_path, model):
    _needs_training_extra()
    from rotipbot.perception.learned import train_segmentation
    from rotipbot.tactile.datasets import SegmentationSetConfig, write_segmentation_set

    write_segmentation_set(
        model,
        load_optics(),
        tmp_path / "data",
        SegmentationSetConfig(base_images=4, augmentations=2, scenes=(("flat", 1.0),)),
    )
    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
        card = pool.submit(
            train_segmentation,
            tmp_path / "data",
            tmp_path / "mix.onnx",
            input_hw=(96, 128),
            epochs=2,
            batch_size=4,
            colour_mix=True,
        ).result()
        with pytest.raises(Exception, match="colour mixing acts on the relative change"):
            pool.submit(
                train_segmentation,
                tmp_path / "data",
                tmp_path / "rgb.onnx",
                input_mode="rgb",
                colour_mix=True,
            ).result()
    assert "orthogonal" in card["augment"]
    frame, ref, _ = _flat_press(model)
    assert OnnxSegmenter(tmp_path / "mix.onnx")(frame, ref).shape == (480, 640)
