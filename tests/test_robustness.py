"""Arbitrary input at the public entry points: each answer is a named project error or a
result that satisfies its invariants, never a bare numpy/OpenCV traceback."""

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from rotipbot.exceptions import RotipbotError
from rotipbot.geometry import se3
from rotipbot.hardware.interfaces import TactileFrame
from rotipbot.perception import estimate_contact_plane
from rotipbot.perception.segmentation import ClassicalSegmenter
from rotipbot.sensor import load_calibration

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
dtypes = st.sampled_from([np.uint8, np.int16, np.float32, np.float64, np.bool_])


@FAST
@given(st.data())
def test_contact_plane_on_any_mask(model, data):
    shape = data.draw(st.sampled_from([(480, 640), (480, 640, 3), (10, 10), (640, 480)]))
    mask = data.draw(hnp.arrays(data.draw(dtypes), shape, elements=st.integers(0, 1)))
    try:
        cp = estimate_contact_plane(mask, model)
    except RotipbotError:
        return
    assert np.isclose(np.linalg.norm(cp.normal), 1.0) and np.all(np.isfinite(cp.point))
    assert cp.area_px == int((np.asarray(mask) != 0).sum())


@FAST
@given(hnp.arrays(np.float64, st.tuples(st.integers(1, 20), st.just(2)), elements=floats))
def test_backprojection_of_any_pixels(model, px):
    try:
        bp = model.backproject(px)
    except RotipbotError:
        return
    pts = bp.points[bp.valid]
    # valid points lie on the membrane: on the hemisphere (distance r from the centre) or the cylinder
    c, r = model.membrane.centre, model.membrane.radius
    radial = np.where(
        pts[:, 2] >= c[2], np.linalg.norm(pts - c, axis=1), np.linalg.norm((pts - c)[:, :2], axis=1)
    )
    assert np.allclose(radial, r, atol=1e-9) and np.all(np.isnan(bp.points[~bp.valid]))


@FAST
@given(hnp.arrays(np.float64, (4, 4), elements=floats))
def test_se3_helpers_on_any_matrix(M):
    try:
        T = se3.inverse(M)
    except RotipbotError:
        return
    np.testing.assert_allclose(T @ M, np.eye(4), atol=1e-6)


@FAST
@given(st.data())
def test_tactile_frames_and_segmenters_on_any_array(data):
    shape = data.draw(st.sampled_from([(48, 64, 3), (48, 64), (48, 64, 4), (0, 64, 3)]))
    image = data.draw(hnp.arrays(data.draw(dtypes), shape))
    try:
        f = TactileFrame(image, 0.0, data.draw(floats), np.eye(4))
    except RotipbotError:
        return
    assert f.image.dtype == np.uint8 and f.image.ndim == 3 and np.isfinite(f.spin)
    ref = np.full(f.image.shape, 100, np.uint8)
    try:
        m = ClassicalSegmenter()(f.image, ref)
    except RotipbotError:
        return
    assert m.shape == f.image.shape[:2] and m.dtype == np.bool_


@FAST
@given(
    st.recursive(
        st.none() | st.booleans() | floats | st.text(max_size=5),
        lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=8), c, max_size=4),
        max_leaves=12,
    )
)
def test_calibration_files_with_any_json(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("cal") / "c.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(RotipbotError):
        load_calibration(path)


@FAST
@given(st.binary(max_size=64))
def test_calibration_files_with_any_bytes(tmp_path_factory, blob):
    path = tmp_path_factory.mktemp("cal") / "c.json"
    path.write_bytes(blob)
    with pytest.raises(RotipbotError):
        load_calibration(path)


JSON_DOCS = st.recursive(
    st.none() | st.booleans() | floats | st.text(max_size=5),
    lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=8), c, max_size=4),
    max_leaves=12,
)


@FAST
@given(st.one_of(JSON_DOCS, st.binary(max_size=64)))
def test_rig_calibration_and_cell_files_with_any_content(tmp_path_factory, doc):
    from rotipbot.hardware.cell import load_cell
    from rotipbot.hardware.rig import load_rig_calibration

    path = tmp_path_factory.mktemp("cell") / "f.json"
    path.write_bytes(doc) if isinstance(doc, bytes) else path.write_text(json.dumps(doc))
    for load in (load_rig_calibration, load_cell):
        with pytest.raises(RotipbotError):
            load(path)


@FAST
@given(st.data())
def test_marker_detection_on_any_frame_camera_and_length(data):
    from rotipbot.vision.aruco import detect_marker

    rgb = data.draw(
        hnp.arrays(data.draw(dtypes), data.draw(st.sampled_from([(48, 64, 3), (48, 64), (48, 64, 4)])))
    )
    K = data.draw(hnp.arrays(np.float64, (3, 3), elements=floats))
    depth = data.draw(
        st.none() | hnp.arrays(data.draw(dtypes), data.draw(st.sampled_from([(48, 64), (24, 64)])))
    )
    try:
        pose = detect_marker(rgb, K, data.draw(floats), depth=depth)
    except RotipbotError:
        return
    T = np.asarray(pose.T_C_M)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6)


@FAST
@given(
    st.integers(-5, 20),
    st.integers(-5, 20),
    floats,
    floats,
    st.sampled_from(["printer", "coated", "nope", ""]),
)
@example(1, 1, 76.0, 0.0, "printer")  # a stand tilted past what the cell holds
@example(1, 1, float("nan"), 0.0, "printer")
def test_episode_configs_with_any_numbers(n_sheets, target, tilt, drop, material):
    from rotipbot.sim.episode import EpisodeConfig

    try:
        cfg = EpisodeConfig(
            material=material, n_sheets=n_sheets, target=target, stand_tilt_deg=tilt, drop_tactile=drop
        )
    except RotipbotError:
        return
    assert (
        1 <= cfg.target <= cfg.n_sheets and 0.0 <= cfg.drop_tactile <= 1.0 and 0 <= cfg.stand_tilt_deg <= 75
    )
