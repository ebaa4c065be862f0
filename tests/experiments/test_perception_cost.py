import json
import math

from rotipbot.experiments.perception_cost import STAGES, perception_cost, write_perception_cost


def test_each_stage_is_timed_in_the_loop_and_on_a_30_hz_stream_of_the_same_frames(tmp_path):
    cost = perception_cost(frames=6)
    assert set(cost["median_ms"]) == {"render (simulation only)", *STAGES}
    assert set(cost["stream_ms"]) == set(STAGES)
    for ms in (*cost["median_ms"].values(), *cost["stream_ms"].values()):
        assert math.isfinite(ms) and ms > 0
    assert math.isclose(cost["sequential_ms"], sum(cost["median_ms"][k] for k in STAGES))
    assert math.isclose(cost["stream_sequential_ms"], sum(cost["stream_ms"].values()))
    assert 0 < cost["perception_ms"] and 0 < cost["stream_perception_ms"]
    assert cost["with_render_ms"] > cost["perception_ms"] and cost["frames"] == 6
    assert cost["edges"] is None  # the shipped sheet-end finder
    json_path, png_path = write_perception_cost(cost, tmp_path)
    stored = json.loads(json_path.read_text())
    assert stored["stream_ms"] == cost["stream_ms"] and "versions" in stored["environment"]
    assert png_path.read_bytes()[:4] == b"\x89PNG"


def test_the_cost_names_the_sheet_end_finder_it_timed(tmp_path):
    from rotipbot.perception.edges import shipped_detector

    path = str(shipped_detector())
    assert perception_cost(frames=3, edges=path)["edges"] == path
