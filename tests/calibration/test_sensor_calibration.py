from dataclasses import replace

import numpy as np
import pytest

from rotipbot.calibration.sensor import (
    calibrate_intrinsics,
    calibrate_offsets,
    load_offset_data,
)
from rotipbot.exceptions import CalibrationDataError
from rotipbot.sensor.synthetic import calibration_set, write_calibration_set


@pytest.fixture(scope="module")
def truth_and_set(model):
    truth = model.with_offset([0.0004, -0.0003, 0.0226])
    truth = replace(truth, intrinsics=replace(truth.intrinsics, fx=246.0, fy=238.0, cx=324.0, cy=236.5))
    return truth, calibration_set(truth, np.random.default_rng(7))


def test_intrinsics_recovered(truth_and_set):
    truth, cs = truth_and_set
    res = calibrate_intrinsics(cs.checkerboards)
    i, t = res.intrinsics, truth.intrinsics
    assert res.rms_px < 0.3
    assert abs(i.fx - t.fx) < 1.0 and abs(i.fy - t.fy) < 1.0
    assert abs(i.cx - t.cx) < 1.0 and abs(i.cy - t.cy) < 1.0


def test_offsets_recovered_from_nominal(truth_and_set, model):
    truth, cs = truth_and_set
    start = replace(model, intrinsics=truth.intrinsics)  # intrinsics first, as in Appendix D
    res = calibrate_offsets(start, cs.vertical, cs.tilted)
    np.testing.assert_allclose(res.model.membrane.offset[:2], truth.membrane.offset[:2], atol=5e-5)
    assert res.model.membrane.offset[2] == pytest.approx(truth.membrane.offset[2], abs=1e-4)
    assert max(res.normal_errors_deg) < 0.5 < max(res.initial_normal_errors_deg)


def test_sign_flipped_normals_are_refused_not_fitted(truth_and_set, model):
    truth, cs = truth_and_set
    start = replace(model, intrinsics=truth.intrinsics)
    flipped = [(m, -np.asarray(n)) for m, n in cs.tilted]  # normals pointing into the surface
    with pytest.raises(CalibrationDataError, match="towards the sensor|bound"):
        calibrate_offsets(start, cs.vertical, flipped)


def test_manifest_round_trip(tmp_path, truth_and_set):
    truth, cs = truth_and_set
    manifest = write_calibration_set(cs, truth, tmp_path)
    vertical, tilted = load_offset_data(manifest)
    assert len(vertical) == len(cs.vertical) and len(tilted) == len(cs.tilted)
    np.testing.assert_array_equal(vertical[0], cs.vertical[0])
    np.testing.assert_allclose(tilted[1][1], cs.tilted[1][1])


def test_calibration_data_errors(model):
    blank = np.full((480, 640), 128, np.uint8)
    with pytest.raises(CalibrationDataError, match="found in 0 of 3"):
        calibrate_intrinsics([blank] * 3)
    with pytest.raises(CalibrationDataError, match="two tilted"):
        calibrate_offsets(model, [np.ones((480, 640), bool)], [])
