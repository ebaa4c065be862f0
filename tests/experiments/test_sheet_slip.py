"""The grasp-error study on the 3-D sheet: Coulomb decides where the sheet gives way."""

import pytest

from rotipbot.experiments.sheet_slip import SheetSlipConfig, run_sheet_slip, write_sheet_slip


@pytest.mark.slow
def test_a_passive_tip_that_presses_too_little_lets_the_sheet_slide_under_it(tmp_path):
    """At 1 N the passive tip holds at most mu_finger x 1 N = 0.5 N, less than the active tip
    pushes with, so the buckle between the tips draws the sheet in under it. A mesh coarser
    than 10 mm cannot buckle and its tip slips instead."""
    cfg = SheetSlipConfig(cases=("aligned", "passive tip at 1 N"), squeeze_time=0.5, fine=0.01)
    r = run_sheet_slip(cfg)["cases"]
    assert r["passive tip at 1 N"]["passive_slip_mm"] > 5 * max(r["aligned"]["passive_slip_mm"], 0.3)
    assert r["passive tip at 1 N"]["sheet_shift_along_mm"] < -1.0  # drawn back towards the corner
    json_path, png_path = write_sheet_slip({"cases": r, "config": {}}, tmp_path)
    assert json_path.is_file() and png_path.read_bytes()[:4] == b"\x89PNG"
