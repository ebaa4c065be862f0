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


def test_a_record_names_the_sheet_end_finder_it_was_made_with(tmp_path):
    """Records of the shipped finder keep the config they always had (no ``edges`` key), so
    they are replayed; another finder's file is in the config and in the code digest, so its
    records are never taken for the shipped one's; a missing file is refused up front."""
    from rotipbot.experiments.counter_replay import record_code
    from rotipbot.perception.edges import shipped_detector

    base = dict(materials=("printer",), seeds=(1,), n_sheets=3, target=2)
    assert "edges" not in FeedRecordConfig(**base).to_dict()
    det = shipped_detector()
    if det is None:
        pytest.skip("no shipped detector in this checkout")
    other = tmp_path / "other.onnx"
    other.write_bytes(det.read_bytes() + b"\0")
    assert FeedRecordConfig(**base, edges=str(other)).to_dict()["edges"] == str(other)
    assert set(record_code("oracle")) == {"models"}
    assert record_code("oracle", str(other))["edges"] != record_code("oracle", str(det))["edges"]
    with pytest.raises(InvalidInputError, match="no sheet-end model"):
        FeedRecordConfig(**base, edges=str(tmp_path / "none.onnx"))
