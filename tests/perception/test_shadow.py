import numpy as np

from rotipbot.exceptions import ImplausibleFrameError
from rotipbot.hardware.interfaces import TactileFrame
from rotipbot.perception.pipeline import ShadowPerception


class Fixed:
    """A perception that finds one edge at a fixed pixel, or rejects every frame."""

    loses_edges = True

    def __init__(self, name: str, u: float, rejects: bool = False) -> None:
        self.name, self.u, self.rejects = name, u, rejects

    def contact(self, frame):
        if self.rejects:
            raise ImplausibleFrameError("black frame")
        return np.ones(frame.image.shape[:2], bool)

    def edges(self, frame, contact):
        return np.array([[self.u, 240.0]])


def frame(t: float) -> TactileFrame:
    return TactileFrame(np.zeros((480, 640, 3), np.uint8), t, 0.0, np.eye(4))


def test_the_primary_decides_and_the_shadow_is_kept_per_frame():
    p = ShadowPerception(Fixed("a", 100.0), Fixed("b", 200.0))
    for t in (0.0, 1 / 30):
        f = frame(t)
        assert p.edges(f, p.contact(f)).tolist() == [[100.0, 240.0]]
    assert {t: e.tolist() for t, e in p.shadowed.items()} == {0.0: [[200.0, 240.0]], 1 / 30: [[200.0, 240.0]]}


def test_a_shadow_that_rejects_a_frame_sees_nothing_there_and_the_episode_goes_on():
    p = ShadowPerception(Fixed("a", 100.0), Fixed("b", 200.0, rejects=True))
    f = frame(0.5)
    assert p.edges(f, p.contact(f)).tolist() == [[100.0, 240.0]] and p.shadowed[0.5].shape == (0, 2)


class Scored(Fixed):
    """Finds edges at u = 200 (score 0.9) and u = 300 (score 0.1), above the threshold asked."""

    def scored_edges(self, frame, contact, conf=None):
        rows = np.array([[200.0, 240.0, 0.9], [300.0, 240.0, 0.1]])
        return rows[rows[:, 2] >= (0.25 if conf is None else conf)]

    def edges(self, frame, contact):
        return self.scored_edges(frame, contact)[:, :2]


def test_a_scoring_shadow_is_kept_with_its_scores_down_to_the_floor():
    p = ShadowPerception(Fixed("a", 100.0), Scored("b", 0.0), score_floor=0.05)
    f = frame(0.0)
    assert p.edges(f, p.contact(f)).tolist() == [[100.0, 240.0]]  # the primary still decides
    assert p.shadowed[0.0].tolist() == [[200.0, 240.0, 0.9], [300.0, 240.0, 0.1]]
    plain = ShadowPerception(Fixed("a", 100.0), Scored("b", 0.0))  # no floor: its edges as it finds them
    assert plain.edges(f, plain.contact(f)).tolist() == [[100.0, 240.0]]
    assert plain.shadowed[0.0].tolist() == [[200.0, 240.0]]
