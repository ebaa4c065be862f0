import json

import cv2
import numpy as np
import pytest

from rotipbot.calibration.presses import press_masks, write_labelled_set
from rotipbot.exceptions import CalibrationError
from rotipbot.sensor.synthetic import plane_press_mask
from rotipbot.tactile import TactileRenderer, load_optics, scenes


def iou(a, b):
    return np.logical_and(a, b).sum() / np.logical_or(a, b).sum()


def write_presses(folder, model, presses, rng):
    renderer = TactileRenderer(model, load_optics())
    cv2.imwrite(str(folder / "free.png"), renderer.reference(rng)[:, :, ::-1])
    rows = []
    for k, (n, d) in enumerate(presses):
        img = renderer.render(scenes.press(model, n, d, scenes.flat()).depth, rng=rng).image
        cv2.imwrite(str(folder / f"p{k}.png"), img[:, :, ::-1])
        rows.append({"image": f"p{k}.png", "normal_C": list(n), "depth_m": d})
    (folder / "presses.json").write_text(json.dumps({"reference": "free.png", "presses": rows}))
    return folder / "presses.json", renderer


def test_presses_get_the_sensor_models_masks(model, tmp_path, rng):
    presses = [((0.0, 0.0, -1.0), 0.0012), ((0.0, 0.5, -0.866), 0.0018), ((0.34, -0.2, -0.92), 0.0009)]
    path, renderer = write_presses(tmp_path, model, presses, rng)
    reference, frames, masks = press_masks(model, path)
    assert reference.shape == (480, 640, 3) and len(frames) == len(masks) == 3
    for (n, d), m in zip(presses, masks):
        np.testing.assert_array_equal(m, plane_press_mask(model, n, d))
        # and the rendered contact (elastomer smoothing, a contact threshold) agrees with it
        assert iou(m, renderer.render(scenes.press(model, n, d, scenes.flat()).depth).mask) > 0.9
    info = write_labelled_set(tmp_path / "set", reference, frames, masks, augmentations=3)
    assert info["counts"]["train"] == 9
    names = [
        sorted(p.name for p in (tmp_path / "set" / "train" / sub).glob("*.png"))
        for sub in ("images", "references", "masks")
    ]
    assert names[0] == names[1] == names[2] and len(names[0]) == 9
    m0 = cv2.imread(str(tmp_path / "set" / "train" / "masks" / "0000_00.png"), cv2.IMREAD_GRAYSCALE) > 127
    np.testing.assert_array_equal(m0, masks[0])


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda d: d.pop("reference"), "not a press manifest"),
        (lambda d: d.update(presses=[]), "no presses"),
        (lambda d: d["presses"][0].update(normal_C=[0, 0, 0]), "non-zero"),
        (lambda d: d["presses"][0].update(depth_m=-0.001), "depth_m"),
        (lambda d: d["presses"][0].update(image="missing.png"), "cannot read"),
    ],
)
def test_bad_press_manifests_are_refused_by_name(model, tmp_path, rng, change, match):
    path, _ = write_presses(tmp_path, model, [((0.0, 0.0, -1.0), 0.0012)], rng)
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(CalibrationError, match=match):
        press_masks(model, path)
