import json

from rotipbot.experiments.sim_speed import (
    SimSpeedConfig,
    run_sim_speed,
    write_sim_speed,
)


def test_sim_speed_small_run_writes_results(tmp_path):
    cfg = SimSpeedConfig(
        stack_sizes=(1, 3),
        roll_time=0.3,
        episode_sheets=2,
        episode_roll_time=0.3,
        fidelity_roll_time=0.3,
        fidelity_seeds=2,
    )
    res = run_sim_speed(cfg)
    assert set(res["real_time_factor"]) == {"1", "3"} and all(v > 0 for v in res["real_time_factor"].values())
    fid = res["fidelity"]
    assert {"same_sheets_move", "feed_rel_diff", "force_rel_diff", "within_20_percent"} <= set(fid)
    assert fid["placements"] == 2 and len(fid["moved_sheets_full"]) == 2
    # the reduced stack is the full one where it matters: the top sheet (2 of 3), and only it, moves in both
    assert fid["moved_sheets_reduced"] == fid["moved_sheets_full"] == [[2], [2]]
    assert fid["same_sheets_move"] == 2 and fid["feed_rel_diff"] < 0.3
    # the press is force-controlled: both models push with the same ~4.4 N
    assert fid["force_rel_diff"]["active_normal_n"] < 0.2
    js, png = write_sim_speed(res, tmp_path)
    assert json.loads(js.read_text())["episode_wall_s"] > 0
    assert png.read_bytes()[:4] == b"\x89PNG"
