import numpy as np

from rotipbot.perception.pipeline import plausibility
from rotipbot.sensor.synthetic import plane_press_mask
from rotipbot.tactile import TactileRenderer, load_optics, scenes


def test_real_looking_frames_pass_and_noise_does_not(model, rng):
    renderer = TactileRenderer(model, load_optics())
    ref = renderer.reference(rng)
    n = [0.0, 0.3, -0.95]
    frame = renderer.render(scenes.press(model, n, 0.002, scenes.flat()).depth, rng=rng).image
    assert plausibility(frame, ref, plane_press_mask(model, n, 0.002)) is None
    assert plausibility(renderer.reference(rng), ref, np.zeros((480, 640), bool)) is None
    noise = rng.integers(0, 256, frame.shape, dtype=np.uint8)
    assert "almost everywhere" in plausibility(noise, ref, np.zeros((480, 640), bool))
    assert "contact segmented over" in plausibility(frame, ref, np.ones((480, 640), bool))
    dim = (frame * 0.4).astype(np.uint8)  # the LEDs at 40 %: not the sensor the reference shows
    assert plausibility(dim, ref, np.zeros((480, 640), bool)) is not None
