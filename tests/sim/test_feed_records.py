"""A recorded feeding holds, per feed frame, both perceptions' edges and the truth."""

from __future__ import annotations

import numpy as np
import pytest

from rotipbot.exceptions import InvalidInputError
from rotipbot.experiments.counter_replay import replay
from rotipbot.perception.counting import feed_counter
from rotipbot.sim.feed_records import SCORE_FLOOR, FeedRecordConfig, record_feedings


@pytest.mark.slow
def test_a_recorded_feeding_replays_to_the_oracles_counts_and_resumes(tmp_path):
    cfg = FeedRecordConfig(materials=("printer",), seeds=(0,), n_sheets=3, target=2)
    (r,) = record_feedings(tmp_path, cfg)
    frames = r["frames"]
    assert r["aborted"] is None and r["counted"] == 2
    fed = [f["fed"] for f in frames]
    assert np.all(np.diff(fed) >= 0) and fed[-1] >= 2  # the truth: sheets only ever enter the gap
    assert any(f["learned"] for f in frames)  # the shadow saw edges on some frames
    # ... each with its score, down to the floor, so that any higher threshold can be replayed
    assert all(len(f["learned_scores"]) == len(f["learned"]) for f in frames)
    assert min(s for f in frames for s in f["learned_scores"]) >= SCORE_FLOOR
    # the oracle's logged edges, replayed through its counter, stop where the episode stopped
    counts = replay(frames, "oracle", feed_counter(r["step_m"], refind=False))
    assert counts[-1] == 2 and counts[-2] < 2
    path = tmp_path / "feedings" / "printer_000.json"
    stamp = path.stat().st_mtime_ns
    assert record_feedings(tmp_path, cfg) == [r] and path.stat().st_mtime_ns == stamp  # resumed


def test_record_config_refuses_what_cannot_be_recorded():
    with pytest.raises(InvalidInputError, match="material"):
        FeedRecordConfig(materials=("cardboard",))
    with pytest.raises(InvalidInputError, match="target"):
        FeedRecordConfig(n_sheets=3, target=5)
