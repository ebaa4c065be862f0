import math
from dataclasses import replace

import numpy as np
import pytest

from rotipbot.exceptions import CalibrationError, InvalidInputError
from rotipbot.geometry import rotation_about
from rotipbot.perception.segmentation import ClassicalSegmenter
from rotipbot.sensor import load_calibration, save_calibration
from rotipbot.sensor.synthetic import plane_press_mask
from rotipbot.tactile import TactileRenderer, load_optics, scenes


@pytest.fixture(scope="module")
def renderer(model):
    return TactileRenderer(model, load_optics("rotip_default"))


def iou(a, b):
    return (a & b).sum() / (a | b).sum()


def tilted(deg, azimuth=0.0):
    return (
        rotation_about("z", math.radians(azimuth))
        @ rotation_about("x", math.radians(deg))
        @ np.array([0.0, 0.0, -1.0])
    )


def test_empty_scene_renders_the_background(renderer, rng):
    f = renderer.render(np.zeros((480, 640), np.float32), rng=rng)
    assert f.image.shape == (480, 640, 3) and f.image.dtype == np.uint8
    assert not f.mask.any() and f.boxes == ()
    assert (
        np.abs(f.image.astype(float) - np.clip(renderer.background, 0, 255)).mean() < 2.5
    )  # camera noise only


@pytest.mark.parametrize("deg", [0.0, 25.0, 45.0])
def test_mask_matches_the_geometry(model, renderer, rng, deg):
    n = tilted(deg, 30.0)
    c = scenes.press(model, n, 0.0018, scenes.flat())
    f = renderer.render(c.depth, c.object_id, rng=rng)
    assert iou(f.mask, plane_press_mask(model, n, 0.0018)) > 0.95
    assert f.boxes == ()  # a flat surface has no sheet edges


def test_coarse_indentation_maps_from_the_simulator_are_accepted(model, renderer, rng):
    c = scenes.press(model, tilted(10), 0.002, scenes.flat())
    coarse = c.depth[::4, ::4].copy()
    f = renderer.render(coarse, rng=rng)
    assert iou(f.mask, renderer.render(c.depth, rng=rng).mask) > 0.9


def test_sheet_edges_and_corners_are_labelled(model, renderer, rng):
    straight = scenes.press(model, [0, 0, -1.0], 0.002, scenes.sheet_stack([(0.0, 0.0)], 1e-4))
    f = renderer.render(straight.depth, straight.object_id, rng=rng)
    assert [b.label for b in f.boxes] == ["edge"]
    b = f.boxes[0]
    edge_px = model.project(
        np.array([[0.0, 0.0, model.membrane.top[2] - 0.001]])
        + [[model.membrane.offset[0], model.membrane.offset[1], 0]]
    )[0]
    assert b.x0 <= edge_px[0] <= b.x1  # the edge runs through the tip's axis (a = 0)
    corner = scenes.press(model, [0, 0, -1.0], 0.002, scenes.sheet_stack([(0.0015, 0.0)], 1e-4, corner=True))
    assert "corner" in [b.label for b in renderer.render(corner.depth, corner.object_id, rng=rng).boxes]


def test_spin_turns_the_contact_about_the_axis(model, renderer, rng):
    n = tilted(35)
    masks = [
        renderer.render(scenes.press(model, n, 0.002, scenes.flat(), spin=s).depth, rng=rng).mask
        for s in (0.0, math.pi / 2)
    ]
    cx, cy = renderer.axis_px
    angles = []
    for m in masks:
        ys, xs = np.nonzero(m)
        angles.append(math.degrees(math.atan2(ys.mean() - cy, xs.mean() - cx)))
    turn = (angles[1] - angles[0] + 180) % 360 - 180
    assert abs(abs(turn) - 90) < 6


def test_fast_spin_blurs(model, renderer):
    c = scenes.press(model, tilted(35), 0.002, scenes.flat())  # a contact off the spin axis
    ys, xs = np.nonzero(c.depth > 0)
    win = np.s_[ys.min() : ys.max(), xs.min() : xs.max()]
    renderer_noiseless = TactileRenderer(model, replace(load_optics("rotip_default"), noise_std=0.0))
    still = renderer_noiseless.render(c.depth).image[win].astype(float)
    fast = renderer_noiseless.render(c.depth, spin_rate=math.radians(360)).image[win].astype(float)
    sharp = lambda img: np.abs(np.diff(img, axis=1)).max()
    assert sharp(fast) < 0.7 * sharp(still)  # 12 deg of turn during the exposure smear the rim


def test_an_exposure_smears_what_moves_in_the_cameras_frame_and_keeps_what_rolls_with_the_membrane(model):
    """A sheet's end pressed 60 deg off the spin axis, seen at three instants of one
    exposure: a stack standing still while the tip turns 6 deg (180 deg/s) sweeps through
    the camera's frame and blurs; a sheet rolling with the membrane is at the same pixels
    at every instant, so its frame is the still one. The contact is the frame's own."""
    quiet = TactileRenderer(model, replace(load_optics("rotip_default"), noise_std=0.0))
    stack = scenes.sheet_stack([(0.0, 0.0)], 1e-4)
    n = tilted(60)
    now = scenes.press(model, n, 0.002, stack)
    ys, xs = np.nonzero(now.depth > 0)
    win = np.s_[ys.min() : ys.max(), xs.min() : xs.max()]
    still = quiet.render(now.depth)
    swept = [scenes.press(model, n, 0.002, stack, spin=-math.radians(a)).depth for a in (3.0, 6.0)]
    smeared = quiet.render(now.depth, during=swept)
    rolled = quiet.render(now.depth, during=[now.depth, now.depth])
    sharp = lambda f: np.percentile(np.hypot(*np.gradient(f.image[win].mean(axis=2))), 99)
    assert np.abs(rolled.image.astype(float) - still.image).max() <= 1.0  # rounding only
    assert sharp(smeared) < 0.9 * sharp(still)
    assert (smeared.mask == still.mask).all()


def test_two_sensors_render_differently(model, rng):
    other = load_calibration("rotip_b")
    a = TactileRenderer(model, load_optics("rotip_default"))
    b = TactileRenderer(other, load_optics("rotip_b"))
    assert np.abs(a.background - b.background).mean() > 5.0
    n = tilted(20)
    ma = a.render(scenes.press(model, n, 0.002, scenes.flat()).depth, rng=rng).mask
    mb = b.render(scenes.press(other, n, 0.002, scenes.flat()).depth, rng=rng).mask
    assert iou(ma, mb) < 0.95  # the same press lands elsewhere on a differently assembled sensor


def test_bad_inputs(renderer, tmp_path):
    with pytest.raises(InvalidInputError, match="2-D float"):
        renderer.render(np.zeros((480, 640, 3), np.float32))
    with pytest.raises(InvalidInputError, match="aspect"):
        renderer.render(np.zeros((100, 100), np.float32))
    save_calibration(renderer.model, tmp_path / "calibration.json")
    with pytest.raises(CalibrationError, match="no optics.json"):
        load_optics(tmp_path)
    (tmp_path / "optics.json").write_text('{"format": "rotipbot-sensor-optics", "version": 1}')
    with pytest.raises(CalibrationError, match="malformed"):
        load_optics(tmp_path)


def test_classical_segmenter_recovers_contacts(model, renderer, rng):
    seg, reference = ClassicalSegmenter(), renderer.reference(rng)
    for deg in (0.0, 30.0):
        n = tilted(deg, 45.0)
        f = renderer.render(scenes.press(model, n, 0.0015, scenes.flat()).depth, rng=rng)
        assert iou(seg(f.image, reference), plane_press_mask(model, n, 0.0015)) > 0.85
    assert not seg(renderer.reference(rng), reference).any()
    with pytest.raises(InvalidInputError, match="uint8"):
        seg(np.zeros((480, 640, 3), np.float32), reference)
    with pytest.raises(InvalidInputError, match="HxWx3"):
        seg(np.zeros((480, 640), np.uint8), reference)


def test_edge_map_is_a_band_along_the_top_sheets_end_inside_the_contact():
    """Sheet 1 lies on sheet 0 and ends at column 100: the step lies between columns 99
    and 100 (both sides are marked), the 5 px band covers columns 97-102, and only the
    contact's rows (10-49, widened by 2)."""
    from rotipbot.tactile.render import edge_map

    ids = np.zeros((60, 200), np.int16)
    ids[:, :100] = 1
    mask = np.zeros((60, 200), bool)
    mask[10:50, 20:180] = True
    band = edge_map(ids, mask, width_px=5)
    rows, cols = np.nonzero(band)
    assert set(cols) == set(range(97, 103))
    assert (rows.min(), rows.max()) == (8, 51)
    assert not edge_map(ids, np.zeros_like(mask)).any()  # nothing outside the contact
    assert not edge_map(np.ones_like(ids), mask).any()  # one sheet everywhere: no end
