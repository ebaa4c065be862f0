import json

import numpy as np

from rotipbot.experiments.plane import (
    PlaneSweepConfig,
    run_plane_sweep,
    write_plane_results,
)


def test_sweep_meets_paper_and_writes_results(model, tmp_path):
    cfg = PlaneSweepConfig(angles_deg=tuple(float(a) for a in range(-45, 46, 9)), timing_repeats=1)
    res = run_plane_sweep(model, cfg)
    assert len(res["errors_deg"]) == len(cfg.angles_deg) == 11
    assert res["mean_error_deg"] < 1.51
    assert max(res["spin_deg"]) > 360  # the tip turned more than once
    # truth is (0, 0, 1): every estimate points up
    assert np.all(np.array(res["estimated_normals"])[:, 2] > 0.99)
    js, png = write_plane_results(res, tmp_path)
    doc = json.loads(js.read_text())
    for key in ("angles_deg", "errors_deg", "mean_error_deg", "max_error_deg", "frames_per_second"):
        assert key in doc
    from importlib import metadata

    assert doc["environment"]["versions"]["numpy"] == metadata.version("numpy")  # what it ran with
    assert doc["environment"]["time"].endswith("Z")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sweep_is_reproducible(model):
    cfg = PlaneSweepConfig(angles_deg=(-30.0, 0.0, 30.0), timing_repeats=1, seed=3)
    a, b = run_plane_sweep(model, cfg), run_plane_sweep(model, cfg)
    assert a["errors_deg"] == b["errors_deg"]


def test_sweep_through_rendered_images(model):
    from rotipbot.tactile import load_optics

    cfg = PlaneSweepConfig(angles_deg=(-40.0, -10.0, 20.0, 45.0), timing_repeats=1)
    res = run_plane_sweep(model, cfg, optics=load_optics("rotip_default"))
    assert res["source"] == "images" and res["render_frames_per_second"] > 0
    assert res["mean_error_deg"] < 1.51
