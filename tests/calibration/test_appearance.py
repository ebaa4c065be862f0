from dataclasses import replace

import numpy as np
import pytest

from rotipbot.calibration.appearance import fit_appearance, scaled
from rotipbot.calibration.presses import Press
from rotipbot.exceptions import CalibrationDataError
from rotipbot.tactile import TactileRenderer, load_optics, scenes
from rotipbot.tactile.optics import Led, save_optics


@pytest.mark.slow
def test_fit_recovers_the_optics_the_frames_were_rendered_with(model, tmp_path):
    base = load_optics()
    truth = replace(
        base,
        leds=(Led(100.0, (0.9, 0.35, 0.2)), Led(200.0, (0.3, 0.95, 0.25)), Led(335.0, (0.2, 0.35, 0.9))),
        ambient=0.26,
        specular=0.35,
        vignetting=0.5,
        membrane_rgb=(0.75, 0.82, 0.8),
        exposure=200.0,
    )
    renderer, rng = TactileRenderer(model, truth), np.random.default_rng(0)
    presses = [
        Press(renderer.render(scenes.press(model, n, d, scenes.flat()).depth, rng=rng).image, n, d)
        for n, d in [((0.0, 0.0, -1.0), 0.0012), ((0.0, 0.5, -0.866), 0.0015), ((0.4, -0.3, -0.866), 0.0012)]
    ]
    fit = fit_appearance(model, base, renderer.reference(rng), presses)
    assert fit.rms_before > 15.0 and fit.rms_after < 3.0  # down to the camera noise (2 grey levels)
    for got, want in zip(fit.optics.leds, truth.leds):
        assert abs(got.angle_deg - want.angle_deg) < 2.0
    assert fit.optics.vignetting == pytest.approx(0.5, abs=0.03) and fit.optics.exposure == pytest.approx(
        200.0, abs=5.0
    )
    assert fit.optics.noise_std == base.noise_std  # kept, not fitted
    save_optics(fit.optics, tmp_path)
    assert load_optics(tmp_path / "optics.json") == fit.optics


def test_scaled_sensor_sees_the_same_rays(model):
    small = scaled(model, 0.25)
    assert small.image_shape == (120, 160)
    px = np.array([[319.5, 239.5], [100.0, 50.0]])
    a = model.backproject(px).points
    b = small.backproject((px + 0.5) * 0.25 - 0.5).points
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_a_fit_needs_a_press(model):
    with pytest.raises(CalibrationDataError, match="at least one press"):
        fit_appearance(model, load_optics(), TactileRenderer(model, load_optics()).reference(), [])
