"""The counter replay scored against feedings whose every sheet is known."""

from __future__ import annotations

from rotipbot.experiments.counter_replay import plot_counter_replay, run_counter_replay, stop_errors

STEP = 0.0006  # m fed per frame


def feeding(n: int, every: int = 30, flicker_at: list[int] | None = None) -> dict:
    """Sheet ends entering 6 mm before the tip's axis every ``every`` frames and rolling
    at STEP per frame to 12 mm past it; a sheet counts as fed once its end passes the
    axis. ``flicker_at``: frames where the learned edges also hold a false edge 1 mm
    before the line, moving on with the feed for five frames."""
    frames = []
    for f in range(n * every + 40):
        ends = [-0.006 + (f - k * every) * STEP for k in range(n) if f >= k * every]
        ends = [x for x in ends if x <= 0.012]
        fed = sum(1 for k in range(n) if f >= k * every and -0.006 + (f - k * every) * STEP > 0)
        learned = list(ends)
        for g in flicker_at or []:
            if g <= f < g + 5:
                learned.append(0.0005 + (f - g) * STEP)
        frames.append({"t": f / 30, "fed": fed, "oracle": ends, "learned": learned})
    return {"material": "printer", "seed": 0, "config": {"target": n}, "step_m": STEP, "frames": frames}


def test_stop_errors_read_the_sheets_fed_the_frame_after_each_count():
    frames = [{"fed": x} for x in (0, 1, 1, 1, 2, 3)]
    assert stop_errors(frames, [0, 0, 1, 1, 2, 2], target=3) == [0, 1, None]


def test_clean_feedings_stop_on_the_right_sheet_at_every_target():
    r = run_counter_replay([feeding(4), feeding(6)])
    for name in ("learned", "oracle"):
        assert r["materials"]["printer"][name] == {"exact": 10, "targets": 10, "share": 1.0}
    assert [e["learned"]["final_count"] for e in r["episodes"]] == [4, 6]


def test_a_false_edge_next_to_the_line_is_scored_as_a_count_without_a_sheet(tmp_path):
    """Between the second and third sheets, a false edge appears just before the line and
    crosses it: the shipped counter counts it, so from the third target on the feed stops
    one sheet early; a counter that trusts only edges first seen 3 mm before the line
    does not count it."""
    from rotipbot.perception.counting import feed_counter

    r = run_counter_replay([feeding(4, flicker_at=[52])])
    assert r["episodes"][0]["learned"]["stop_errors"] == [0, 0, -1, -1]
    assert r["episodes"][0]["oracle"]["stop_errors"] == [0, 0, 0, 0]

    def rolled_in_only(step: float, refind: bool):
        c = feed_counter(step, refind=refind)
        c.min_run = 0.003
        return c

    r = run_counter_replay([feeding(4, flicker_at=[52])], counter=rolled_in_only)
    assert r["episodes"][0]["learned"]["stop_errors"] == [0, 0, 0, 0]
    assert plot_counter_replay({"replays": [r, r]}, tmp_path / "c.png").stat().st_size > 0


def test_a_replay_keeps_only_the_edges_scored_at_least_its_threshold():
    """The false edge of the test above, recorded with a low score beside the sheets' ends:
    replayed at the default threshold it is gone, replayed down to its score it counts."""
    rec = feeding(4, flicker_at=[52])
    for f in rec["frames"]:
        f["learned_scores"] = [0.1 if x not in f["oracle"] else 0.8 for x in f["learned"]]
    assert run_counter_replay([rec])["episodes"][0]["learned"]["stop_errors"] == [0, 0, 0, 0]
    low = run_counter_replay([rec], conf=0.1)
    assert low["conf"] == 0.1 and low["episodes"][0]["learned"]["stop_errors"] == [0, 0, -1, -1]


def test_the_detectors_recall_is_read_where_each_end_lies_along_the_feed():
    """A detector blind within 3 mm before the tip's axis, and below its threshold past
    9 mm: those bins find nothing, every other bin finds every end the oracle saw; one
    false edge in 5 frames is counted against it."""
    from rotipbot.experiments.counter_replay import detector_recall

    r = feeding(3)
    for f in r["frames"]:
        f["learned"] = [x for x in f["oracle"] if not -0.003 <= x < 0.0]
        f["learned_scores"] = [0.1 if x >= 0.009 else 0.9 for x in f["learned"]]
    for f in r["frames"][::5]:
        f["learned"].append(0.02)
        f["learned_scores"].append(0.9)
    d = detector_recall([r], conf=0.25)["materials"]["printer"]
    bins = detector_recall([r])["bins_m"]
    want = {(-0.003, 0.0): 0.0, (0.009, 0.012): 0.0}
    for (lo, hi), got, n in zip(zip(bins[:-1], bins[1:]), d["recall"], d["ends"]):
        if lo < -0.006:
            assert n == 0 and got is None  # ends enter 6 mm before the axis
        else:
            assert n > 0 and got == want.get((round(lo, 6), round(hi, 6)), 1.0)
    assert d["recall_at_line"] == 1.0  # the line, 1.5 mm past the axis, lies in 0-3 mm
    n_learned = sum(sum(s >= 0.25 for s in f["learned_scores"]) for f in r["frames"])
    assert d["false_share"] == len(r["frames"][::5]) / n_learned
