import threading

import numpy as np
import pytest

from rotipbot.exceptions import ImplausibleFrameError
from rotipbot.hardware.interfaces import TactileFrame
from rotipbot.perception.edges import shipped_detector
from rotipbot.perception.learned import shipped_model
from rotipbot.perception.pipeline import LearnedPerception, perceive_tips
from rotipbot.tactile import TactileRenderer, load_optics, scenes


def _frame(image, reference=None):
    return TactileFrame(image=image, timestamp=0.0, spin=0.0, T_E_C=np.eye(4), reference=reference)


class _Recording:
    """Contact: the frame's bright pixels; edges: the mask's centroid; the thread of each call."""

    name, loses_edges = "recording", True

    def __init__(self):
        self.threads: dict[str, str] = {}

    def contact(self, frame):
        self.threads[f"contact {int(frame.image[0, 0, 0])}"] = threading.current_thread().name
        if frame.image[0, 0, 1] == 255:
            raise ImplausibleFrameError("snow")
        return frame.image[:, :, 0] > 100

    def edges(self, frame, contact):
        self.threads[f"edges {int(frame.image[0, 0, 0])}"] = threading.current_thread().name
        v, u = np.nonzero(contact)
        return np.array([[u.mean(), v.mean()]])


def test_the_active_tip_is_segmented_and_searched_here_while_the_passive_one_is_segmented_beside_it():
    active, passive = np.zeros((32, 32, 3), np.uint8), np.zeros((32, 32, 3), np.uint8)
    active[:, :8, 0], active[0, 0, 0] = 200, 1  # contact in the left columns
    passive[20:, :, 0], passive[0, 0, 0] = 200, 2
    p = _Recording()
    masks, centres = perceive_tips(p, {"active": _frame(active), "passive": _frame(passive)}, "active")
    assert list(masks) == ["active", "passive"]
    np.testing.assert_array_equal(masks["active"], active[:, :, 0] > 100)
    np.testing.assert_array_equal(masks["passive"], passive[:, :, 0] > 100)
    v, u = np.nonzero(active[:, :, 0] > 100)  # columns 0-7 but the flag pixel
    np.testing.assert_allclose(centres, [[u.mean(), v.mean()]])
    here = threading.current_thread().name
    assert p.threads["contact 1"] == here and p.threads["edges 1"] == here
    assert p.threads["contact 2"] != here  # the second tip ran on the other thread

    snow = passive.copy()
    snow[0, 0, 1] = 255
    masks, centres = perceive_tips(p, {"active": _frame(active), "passive": _frame(snow)}, "active")
    assert isinstance(masks["passive"], ImplausibleFrameError) and centres is not None
    masks, centres = perceive_tips(p, {"passive": _frame(passive)}, "active")  # no new active frame
    assert list(masks) == ["passive"] and centres is None
    assert perceive_tips(p, {}, "active") == ({}, None)


@pytest.mark.skipif(
    shipped_model() is None or shipped_detector() is None, reason="no shipped models in this checkout"
)
def test_the_shipped_models_side_by_side_give_what_they_give_one_after_the_other(model):
    renderer = TactileRenderer(model, load_optics())
    rng = np.random.default_rng(3)
    ref = renderer.reference(np.random.default_rng(1))
    pairs = []
    for deg in (0.0, 20.0, 35.0):
        a = np.radians(deg)
        n = np.array([0.0, np.sin(a), -np.cos(a)])
        press = renderer.render(scenes.press(model, n, 0.0016, scenes.flat()).depth, rng=rng).image
        pairs.append(
            (_frame(press, ref), _frame(renderer.render(np.zeros(model.image_shape), rng=rng).image, ref))
        )
    alone, together = LearnedPerception(), LearnedPerception()
    for fa, fp in pairs:
        ma, mp = alone.contact(fa), alone.contact(fp)
        ends = alone.edges(fa, ma)
        masks, centres = perceive_tips(together, {"active": fa, "passive": fp}, "active")
        np.testing.assert_array_equal(masks["active"], ma)
        np.testing.assert_array_equal(masks["passive"], mp)
        np.testing.assert_array_equal(centres, ends)
        assert ma.sum() > 10 * max(mp.sum(), 100)  # a press against a free tip
