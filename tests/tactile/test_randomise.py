from dataclasses import replace

import cv2
import numpy as np
import pytest

from rotipbot.exceptions import InvalidInputError
from rotipbot.perception.learned import preprocess
from rotipbot.tactile import TactileRenderer, load_optics, scenes
from rotipbot.tactile.randomise import Appearance, Randomisation, draw_optics, drift

R = Randomisation()


def gap(a, b):
    return abs((a - b + 180.0) % 360.0 - 180.0)


def test_drawn_optics_stay_within_the_documented_ranges():
    base, rng = load_optics(), np.random.default_rng(0)
    new_palettes = 0
    for _ in range(200):
        o = draw_optics(base, rng, R)
        assert R.ambient[0] * base.ambient <= o.ambient <= R.ambient[1] * base.ambient
        assert R.diffuse[0] * base.diffuse <= o.diffuse <= R.diffuse[1] * base.diffuse
        assert R.specular[0] * base.specular <= o.specular <= R.specular[1] * base.specular
        for lo_hi, v in (
            (R.shininess, o.shininess),
            (R.vignetting, o.vignetting),
            (R.noise_std, o.noise_std),
            (R.smoothing_px, o.smoothing_px),
        ):
            assert lo_hi[0] <= v <= lo_hi[1]
        for c, c0 in zip(o.membrane_rgb, base.membrane_rgb):
            assert R.membrane_gain[0] * c0 - 1e-12 <= c <= min(1.0, R.membrane_gain[1] * c0)
        assert all(0.0 <= c <= 1.0 for led in o.leds for c in led.rgb)
        perturbed = len(o.leds) == len(base.leds) and all(
            gap(a.angle_deg, b.angle_deg) <= R.led_angle_deg for a, b in zip(o.leds, base.leds)
        )
        if not perturbed:
            new_palettes += 1
            assert R.led_count[0] <= len(o.leds) <= R.led_count[1]
    assert 60 < new_palettes < 140  # about half, as configured
    still = draw_optics(base, rng, Randomisation(new_palette=0.0, led_angle_deg=0.0, led_gain=(1, 1)))
    assert [(led.angle_deg, led.rgb) for led in still.leds] == [
        (led.angle_deg % 360, led.rgb) for led in base.leds
    ]


def test_what_a_sensor_shares_cancels_in_the_relative_input(model):
    """Exposure, white balance, gel texture and dust scale a frame and its reference alike,
    so the reference-conditioned input barely changes (it would change by tens of percent
    for an RGB-only model)."""
    renderer = TactileRenderer(model, load_optics())
    rng = np.random.default_rng(2)
    frame = renderer.render(
        scenes.press(model, [0.0, 0.3, -0.95], 0.0015, scenes.flat()).depth, rng=rng
    ).image
    ref = renderer.reference(rng)
    shared = Randomisation(
        exposure=(0.7, 0.7),
        white_balance=(0.9, 1.1),
        texture=(0.08, 0.08),
        dust=(20, 20),
        blur_sigma_px=(0, 0),
        jpeg=0.0,
    )
    look = Appearance.draw(model.image_shape, np.random.default_rng(3), shared)
    a, b = look.apply(frame), look.apply(ref)
    assert np.abs(a.astype(float) - frame).mean() > 10  # the images themselves change a lot
    x0, x1 = preprocess(frame, ref, "relative", (120, 160)), preprocess(a, b, "relative", (120, 160))
    assert np.abs(x1 - x0).mean() < 0.1 * np.abs(x0).mean() + 0.02
    rgb0, rgb1 = preprocess(frame, None, "rgb", (120, 160)), preprocess(a, None, "rgb", (120, 160))
    assert np.abs(rgb1 - rgb0).mean() > 0.2


def test_appearance_rejects_images_of_another_size(model):
    look = Appearance.draw(model.image_shape, np.random.default_rng(0))
    with pytest.raises(InvalidInputError, match="does not match"):
        look.apply(np.zeros((10, 10, 3), np.uint8))


def test_drape_shades_beyond_the_contact_without_touching(model):
    base = load_optics()
    depth = scenes.press(model, [0.0, 0.0, -1.0], 0.0008, scenes.sphere(0.004)).depth
    plain, draped = (
        TactileRenderer(model, base),
        TactileRenderer(model, replace(base, drape=0.6, drape_px=10.0)),
    )
    a, b = plain.radiance(depth), draped.radiance(depth)
    np.testing.assert_array_equal(a[1], b[1])  # the same contact
    ring = cv2.dilate(a[1].astype(np.uint8), np.ones((25, 25), np.uint8)).astype(bool) & ~a[1]
    change = lambda img: np.abs(img - plain.background)[ring].mean()  # noqa: E731
    assert change(b[0]) > 2 * change(a[0]) + 1.0


def test_drift_changes_the_reference_within_its_ranges(model):
    ref = TactileRenderer(model, load_optics()).reference(np.random.default_rng(0))
    rng = np.random.default_rng(1)
    for _ in range(10):
        d = drift(ref, rng, Randomisation(drift_field=(0.0, 0.0), drift_shift_px=0.0))
        lit = ref > 40
        ratio = d[lit].astype(float).sum() / ref[lit].astype(float).sum()
        assert R.drift_gain[0] - 0.01 <= ratio <= R.drift_gain[1] + 0.01
    assert drift(ref, rng).shape == ref.shape
