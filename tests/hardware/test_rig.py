import json

import numpy as np
import pytest

from rotipbot.exceptions import CalibrationError, InvalidInputError
from rotipbot.geometry import rotation_about, se3
from rotipbot.hardware import RigCalibration, TactileFrame, load_rig_calibration


def calibration(**kw):
    base = dict(
        T_E_camera=se3.make(p=[0, 0.07, -0.1]),
        finger_spacing=0.045,
        T_E_finger={
            "active": se3.make(p=[-0.0225, 0, 0]),
            "passive": se3.make(rotation_about("z", 0.3), [0.0225, 0, 0]),
        },
        marker_length=0.0225,
        T_M_T=se3.make(rotation_about("x", 0.1), [0.01, -0.02, 0.0]),
    )
    return RigCalibration(**{**base, **kw})


def test_rig_calibration_round_trips_through_its_file(tmp_path):
    cal = calibration()
    back = load_rig_calibration(cal.save(tmp_path / "rig.json"))
    assert np.allclose(back.T_M_T, cal.T_M_T) and np.allclose(
        back.T_E_finger["passive"], cal.T_E_finger["passive"]
    )
    assert (back.finger_spacing, back.marker_length, back.tactile_sensor) == (0.045, 0.0225, "rotip_default")


@pytest.mark.parametrize(
    "change, match",
    [
        ({"finger_spacing": 45.0}, "finger_spacing"),  # millimetres where metres are expected
        ({"marker_length": -0.02}, "marker_length"),
        ({"T_M_T": np.diag([1.0, 1.0, -1.0, 1.0])}, "T_M_T is not a rigid"),  # a reflection
        ({"T_E_camera": se3.make(p=[0, 70, -100])}, "T_E_camera .* m away"),
        ({"T_E_finger": {"active": np.eye(4)}}, "fingers"),
        ({"T_M_T": np.full((4, 4), np.nan)}, "finite"),
    ],
)
def test_implausible_rig_calibrations_are_refused_by_name(change, match):
    with pytest.raises(CalibrationError, match=match):
        calibration(**change)


def test_a_rig_file_of_another_format_or_version_is_refused(tmp_path):
    doc = calibration().to_dict()
    for bad, match in (
        ({**doc, "format": "x"}, "not a rig calibration"),
        ({**doc, "version": 99}, "version 99"),
        ({k: v for k, v in doc.items() if k != "T_M_T"}, "missing T_M_T"),
    ):
        p = tmp_path / "r.json"
        p.write_text(json.dumps(bad))
        with pytest.raises(CalibrationError, match=match):
            load_rig_calibration(p)
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(CalibrationError, match="not valid JSON"):
        load_rig_calibration(tmp_path / "broken.json")


def test_a_tactile_frame_holds_an_rgb_image_only():
    TactileFrame(np.zeros((480, 640, 3), np.uint8), 0.0, 0.0, np.eye(4))
    for image in (
        np.zeros((480, 640), np.uint8),
        np.zeros((480, 640, 3), np.float32),
        np.zeros((480, 640, 4), np.uint8),
    ):
        with pytest.raises(InvalidInputError, match="uint8 HxWx3"):
            TactileFrame(image, 0.0, 0.0, np.eye(4))
    with pytest.raises(InvalidInputError, match="finite"):
        TactileFrame(np.zeros((16, 16, 3), np.uint8), float("nan"), 0.0, np.eye(4))
    # the sensor's no-contact frame rides along, shaped like the image
    TactileFrame(
        np.zeros((480, 640, 3), np.uint8), 0.0, 0.0, np.eye(4), reference=np.zeros((480, 640, 3), np.uint8)
    )
    for ref in (np.zeros((240, 320, 3), np.uint8), np.zeros((480, 640, 3), np.float32)):
        with pytest.raises(InvalidInputError, match="reference frame"):
            TactileFrame(np.zeros((480, 640, 3), np.uint8), 0.0, 0.0, np.eye(4), reference=ref)
