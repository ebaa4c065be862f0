import dataclasses

import numpy as np
import pytest

from rotipbot.exceptions import InvalidInputError
from rotipbot.perception.counting import EdgeCounter, feed_counter


def synthetic_tracks(n_edges, rng, spacing=18, speed=6.0, drop=0.0, dup=0.0, jitter=1.5):
    """Edges entering at x = -120, one every ``spacing`` frames, moving +x at ``speed`` px/frame."""
    frames = []
    for f in range(n_edges * spacing + 60):
        centres = []
        for e in range(n_edges):
            x = -120 + (f - e * spacing) * speed
            if f < e * spacing or x > 160:
                continue
            if rng.random() < drop:
                continue
            p = np.array([319.5 + x, 239.5 + 10 * np.sin(e)]) + rng.normal(0, jitter, 2)
            centres.append(p)
            if rng.random() < dup:
                centres.append(p + rng.normal(0, 3, 2))
        frames.append(centres)
    return frames


@pytest.mark.parametrize("drop, dup", [(0.0, 0.0), (0.3, 0.0), (0.0, 0.4), (0.25, 0.25)])
def test_counts_exactly(rng, drop, dup):
    for n in (1, 5, 10):
        counter = EdgeCounter()
        for centres in synthetic_tracks(n, rng, drop=drop, dup=dup):
            counter.update(centres)
        assert counter.count == n


def test_edge_that_never_crosses_is_not_counted():
    counter = EdgeCounter(threshold=0.0)
    for f in range(50):
        counter.update([[319.5 - 60 + 0.5 * np.sin(f), 239.5]])
    assert counter.count == 0


def test_stops_at_target(rng):
    counter = EdgeCounter()
    for centres in synthetic_tracks(10, rng):
        if counter.update(centres) >= 4:
            break
    assert counter.count == 4


def test_bad_input():
    with pytest.raises(InvalidInputError):
        EdgeCounter().update([[np.nan, 1.0]])
    with pytest.raises(InvalidInputError, match="non-zero"):
        EdgeCounter(direction=(0.0, 0.0))


@pytest.mark.parametrize("blind", [(-30.0, 40.0), (-60.0, 10.0)])
def test_edges_lost_around_the_threshold_still_count_once(rng, blind):
    """A detector that misses every edge over a band of the contact around the threshold
    (as the shipped one does where the tip presses hardest): each edge is found again past
    it and must count, once."""
    for n in (1, 4, 8):
        counter = EdgeCounter(step=6.0, max_missed=15)  # the band is 12 frames wide
        for centres in synthetic_tracks(n, rng, drop=0.1, dup=0.2):
            counter.update([c for c in centres if not blind[0] < c[0] - 319.5 < blind[1]])
        assert counter.count == n


def test_without_refinding_an_edge_lost_across_the_threshold_is_missed(rng):
    """``refind=False`` (for a detector without blind zones) keeps the strict gate."""
    counter = EdgeCounter(step=6.0, max_missed=15, refind=False)
    for centres in synthetic_tracks(3, rng):
        counter.update([c for c in centres if not -30.0 < c[0] - 319.5 < 40.0])
    assert counter.count == 0


@pytest.mark.parametrize("coast_hits, expected", [(2, 3), (0, 0)])
def test_edges_seen_before_the_line_and_lost_beyond_it_count_when_they_coast_past(rng, coast_hits, expected):
    """A detector that loses every edge from just before the threshold on (the blind zone
    where the tip presses hardest) and never finds it again: an edge seen often enough,
    carried on at its own speed, has rolled past the line and counts; without coasting
    none counts."""
    counter = EdgeCounter(step=6.0, max_missed=20, coast_hits=coast_hits)
    for centres in synthetic_tracks(3, rng, drop=0.1):
        counter.update([c for c in centres if c[0] - 319.5 < -30.0])
    assert counter.count == expected


@pytest.mark.parametrize("margin, frame", [(0.0, 10), (12.0, 12)])
def test_an_edge_lost_before_the_line_counts_once_carried_the_margin_past_it(margin, frame):
    """Seen from 60 px before the line to 30 px before it at 6 px per frame, then lost:
    it is carried on at its speed and counts when the carried position is ``margin``
    past the line (at 0 px on frame 10, at 12 px on frame 12)."""
    counter = EdgeCounter(step=6.0, max_missed=20, coast_hits=2, coast_margin=margin)
    counts = [counter.update([[319.5 - 60.0 + 6.0 * f, 239.5]] if f <= 5 else []) for f in range(20)]
    assert counts.index(1) == frame and counts[-1] == 1


@pytest.mark.parametrize("leap, expected", [(np.inf, 1), (4.0, 0)])
def test_a_track_that_leapt_ahead_on_a_false_box_does_not_coast_into_a_count(leap, expected):
    """Seen resting 40 px before the line, then one detection 28 px ahead of that (4.7
    steps in one frame: no fed edge moves that fast) and nothing more: carried on at the
    speed that leap gave it, it would count; with ``coast_leap`` it does not."""
    counter = EdgeCounter(step=6.0, max_missed=20, coast_hits=2, coast_leap=leap)
    for x in (-40.0, -41.0, -40.0, -12.0):
        counter.update([[319.5 + x, 239.5]])
    for _ in range(15):
        counter.update([])
    assert counter.count == expected


def test_a_detection_seen_once_and_lost_does_not_coast_into_a_count():
    counter = EdgeCounter(step=6.0, max_missed=20, coast_hits=2)
    counter.update([[319.5 - 10.0, 239.5]])  # one false detection just before the line
    for _ in range(15):
        counter.update([])
    assert counter.count == 0


@pytest.mark.parametrize("travel, expected", [(12.0, 0), (0.0, 1)])
def test_a_flicker_that_never_travelled_does_not_coast_into_a_count(travel, expected):
    """A false detection held three frames in one place just before the line, then gone:
    a real edge is seen to travel before it is lost, this one is not."""
    counter = EdgeCounter(step=6.0, max_missed=20, coast_hits=3, coast_travel=travel)
    for _ in range(3):
        counter.update([[319.5 - 10.0, 239.5]])
    for _ in range(15):
        counter.update([])
    assert counter.count == expected


@pytest.mark.parametrize("min_run, expected", [(30.0, 1), (-np.inf, 2)])
def test_an_edge_that_pops_up_next_to_the_line_is_not_a_sheet(rng, min_run, expected):
    """One sheet end rolls in from the back of the contact and is counted; 20 frames later
    a spurious edge appears 10 px before the line and moves on past it (a fragment of the
    wrapped sheet's shading): it started too close to the line to be a sheet rolled in."""
    counter = EdgeCounter(step=6.0, min_run=min_run)
    for centres in synthetic_tracks(1, rng, drop=0.1):
        counter.update(centres)
    for f in range(8):
        counter.update([[319.5 - 10.0 + 6.0 * f, 300.0]])
    assert counter.count == expected


@pytest.mark.parametrize("min_hits, expected", [(3, 1), (1, 2)])
def test_two_false_detections_across_the_line_are_not_a_sheet(rng, min_hits, expected):
    """A counted sheet, then a false detection 10 px before the line and another 20 px past
    it two frames later (one track, seen twice): a sheet rolled across the contact is seen
    in many frames, this one only in two."""
    counter = EdgeCounter(step=6.0, min_hits=min_hits)
    for centres in synthetic_tracks(1, rng):
        counter.update(centres)
    counter.update([[319.5 - 10.0, 300.0]])
    counter.update([])
    counter.update([[319.5 + 20.0, 300.0]])
    for _ in range(10):
        counter.update([])
    assert counter.count == expected


def test_an_edge_that_crosses_the_line_on_its_second_detection_counts_on_its_third():
    counter = EdgeCounter(step=6.0, min_hits=3)
    counter.update([[319.5 - 2.0, 239.5]])
    assert counter.update([[319.5 + 4.0, 239.5]]) == 0  # crossed, seen twice: not yet a sheet
    assert counter.update([[319.5 + 10.0, 239.5]]) == 1


@pytest.mark.parametrize("min_density, expected", [(0.5, 1), (0.0, 2)])
def test_sparse_false_detections_that_line_up_across_the_line_are_not_a_sheet(rng, min_density, expected):
    """After a counted sheet, three false boxes 8 frames apart, each where the last one's
    track predicts it (within ``match_px``), cross the line: seen in 3 of 17 frames, they
    are not an edge rolling over the tip, which is seen in most of them."""
    counter = EdgeCounter(step=6.0, max_missed=20, min_hits=3, min_density=min_density)
    for centres in synthetic_tracks(1, rng):
        counter.update(centres)
    for x in (-30.0, -10.0, 12.0):
        counter.update([[319.5 + x, 300.0]])
        for _ in range(7):
            counter.update([])
    assert counter.count == expected


def test_a_second_track_onto_an_edge_carried_on_unseen_is_not_a_new_sheet():
    """A sheet end's track jumps past the line on a false box and counts, then loses the
    edge; 5 frames later the detector finds the edge again behind the track (it slowed
    unseen), too far behind to be the track's, and that new track crosses the line: still
    the same sheet."""
    counter = EdgeCounter(
        step=6.0, max_missed=20, coast_hits=2, back_px=6.0, same_edge=10.0, carried_travel=60.0
    )
    for x in (-40.0, -34.0, -28.0, -22.0, -16.0, -10.0, -4.0, 8.0):
        counter.update([[319.5 + x, 239.5]])
    assert counter.count == 1
    for _ in range(4):
        counter.update([])
    for x in (-3.0, 0.5, 3.0, 6.0, 9.0):
        counter.update([[319.5 + x, 239.5]])
    assert counter.count == 1


def test_the_next_sheet_crossing_soon_after_at_high_speed_is_a_new_sheet():
    """The window in which a held edge vouches for tracks onto it is tip travel, not frames:
    at three times the speed the next sheet's end crosses the line 4 frames after the last
    one was lost, 72 px of feed later, and counts (10 frames would have swallowed it)."""
    counter = EdgeCounter(
        step=18.0, max_missed=20, coast_hits=2, back_px=6.0, same_edge=10.0, carried_travel=60.0
    )
    for x in (-54.0, -36.0, -18.0, -4.0):
        counter.update([[319.5 + x, 239.5]])
    counter.update([[319.5 + 8.0, 239.5]])
    assert counter.count == 1
    for _ in range(3):
        counter.update([])
    for x in (-20.0, -2.0, 16.0):
        counter.update([[319.5 + x, 239.5]])
    assert counter.count == 2


@pytest.mark.parametrize("back, expected", [(0.0015, 1), (0.001, 2)])
def test_a_held_end_that_backs_off_near_the_line_is_not_a_second_sheet(back, expected):
    """The feed counter on a printer feeding as the shipped detector saw it (mm): a sheet
    end rolls past the line at 0.6 mm per frame and counts, then rests while the stack
    settles, is lost for a frame and found again 1.1 mm behind where it was last boxed,
    beside a false box 4.7 mm ahead. Refused its own detection (more than 1 mm back), the
    held track took the false box and the detection started a track that counted the
    sheet again."""
    counter = dataclasses.replace(feed_counter(step=0.000628), back_px=back)
    for x in (-4.3, -3.7, -3.1, -2.5, -1.9, -1.3, -0.7, -0.1, 0.5, 1.1, 1.7, 2.1, 2.1, 2.2, 2.5):
        counter.update([[x * 1e-3, 0.0]])
    assert counter.count == 1
    counter.update([])
    counter.update([[1.4e-3, 0.0], [7.2e-3, 0.0]])
    for x in (1.4, 1.8, 2.5, 2.3, 2.5):
        counter.update([[x * 1e-3, 0.0]])
    assert counter.count == expected


def test_a_flicker_seen_once_is_forgotten_sooner_than_an_edge_seen_twice():
    """Tracks seen once die after ``tentative_missed`` frames: a flicker that waited
    ``max_missed`` frames could take over the detections of an edge arriving later."""
    counter = EdgeCounter(step=6.0, max_missed=20, tentative_missed=2)
    counter.update([[319.5 - 100.0, 100.0], [319.5 - 100.0, 400.0]])
    counter.update([[319.5 - 94.0, 100.0]])  # the first is seen again, the second was a flicker
    lives = []
    for _ in range(25):
        counter.update([])
        lives.append(len(counter.tracks))
    assert lives[:2] == [2, 1] and lives[19] == 1 and lives[20] == 0


def test_along_feed_measures_membrane_points_from_the_tip_axis(offset_model):
    """The one pixel -> feed mapping, against the sensor model: membrane points at known
    distances along a feed direction from the axis, projected to pixels, come back."""
    from rotipbot.geometry import rotation_about
    from rotipbot.perception.counting import along_feed

    m = offset_model
    rng = np.random.default_rng(3)
    d = rotation_about("z", 0.7) @ np.array([1.0, 0.0, 0.0])  # a feed direction across the axis
    s = rng.uniform(-0.006, 0.006, 12)
    # points on the hemisphere (the apex side of its centre), at feed position s and some lateral offset
    lateral = np.cross([0.0, 0.0, 1.0], d)
    t = rng.uniform(-0.004, 0.004, 12)
    h = np.sqrt(m.membrane.radius**2 - s**2 - t**2)
    p = m.membrane.centre + np.outer(s, d) + np.outer(t, lateral) + np.outer(h, [0.0, 0.0, 1.0])
    px = m.project(p)
    got = along_feed(m, px, d)
    assert got.shape == (12, 2) and np.allclose(got[:, 1], 0.0)
    assert np.allclose(got[:, 0], s, atol=2e-5)
    assert along_feed(m, np.zeros((0, 2)), d).shape == (0, 2)


def test_feed_direction_turns_against_the_spin(model):
    """The camera spins with the tip: a fixed feed direction turns the other way in its frame."""
    from rotipbot.perception.counting import feed_direction_C

    a = feed_direction_C([0.0, 0.0, -1.0], 0.0)
    b = feed_direction_C([0.0, 0.0, -1.0], np.pi / 2)
    assert np.isclose(np.linalg.norm(a), 1) and np.isclose(a @ b, 0.0, atol=1e-12)
    assert np.allclose(np.cross(b, a), [0.0, 0.0, 1.0])  # b is a turned by -90 deg about z
