import json

import pytest

from rotipbot.exceptions import CalibrationError
from rotipbot.sensor import load_calibration, save_calibration, shipped_sensors
from rotipbot.sensor.calibration import to_dict


def test_default_is_shipped(model):
    assert "rotip_default" in shipped_sensors()
    assert model.image_shape == (480, 640)


def test_round_trip(tmp_path, offset_model):
    path = save_calibration(offset_model, tmp_path / "sub" / "calibration.json", notes="test")
    again = load_calibration(path)
    assert again == offset_model
    assert load_calibration(tmp_path / "sub").membrane == offset_model.membrane  # a sensor folder


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d.pop("membrane"), "missing key 'membrane'"),
        (lambda d: d.update(version=99), "unsupported version"),
        (lambda d: d.update(format="other"), "'format' must be"),
        (lambda d: d["intrinsics"].update(fx="big"), "'fx' must be"),
        (lambda d: d["intrinsics"].update(fx=-1.0), "focal lengths must be positive"),
        (lambda d: d["membrane"].update(offset=[0.0, 0.0]), "3 numbers"),
        (lambda d: d["membrane"].update(offset=[0.02, 0.0, 0.02]), "inside the membrane"),
        (lambda d: d["image"].update(width=True), "'width' must be int"),
        (lambda d: d["intrinsics"].update(fx=1e-300), "fx = 1e-300 is implausible"),
        (lambda d: d["intrinsics"].update(distortion=[1e6, 0, 0, 0, 0]), "distortion"),
        (
            lambda d: d["intrinsics"].update(distortion=[-3.0, 0, 0, 0, 0]),
            "do not project back|see the membrane",
        ),
        (lambda d: d["membrane"].update(radius=1e6), "radius = 1e\\+06 is implausible"),
        (lambda d: d["intrinsics"].update(cx=5000.0), "cx = 5000 is implausible"),
    ],
)
def test_malformed_files_name_the_problem(tmp_path, model, mutate, message):
    doc = to_dict(model)
    mutate(doc)
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(CalibrationError, match=message):
        load_calibration(path)


def test_binary_files_are_named(tmp_path):
    (tmp_path / "bin.json").write_bytes(bytes(range(256)))
    with pytest.raises(CalibrationError, match="bin.json"):
        load_calibration(tmp_path / "bin.json")


def test_not_json_and_missing(tmp_path):
    (tmp_path / "bad.json").write_text("{nope")
    with pytest.raises(CalibrationError, match="not valid JSON"):
        load_calibration(tmp_path / "bad.json")
    with pytest.raises(CalibrationError, match="no calibration file"):
        load_calibration(tmp_path / "absent.json")
