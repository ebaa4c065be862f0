"""The grasp-error study on the 3-D sheet, against symmetry and Coulomb."""

import pytest

from rotipbot.experiments.sheet_slip import SheetSlipConfig, run_sheet_slip, write_sheet_slip


@pytest.mark.slow
def test_an_aligned_corner_squeeze_feeds_the_sheet_without_turning_it(tmp_path):
    """Along the bisector the scene is symmetric, so the sheet buckles into the gap without
    turning or shifting sideways; a passive tip at 1 N still holds it, because the buckle
    pushes back with less than the 0.5 N (mu_finger x 1 N) that tip can hold."""
    cfg = SheetSlipConfig(cases=("aligned", "passive tip at 1 N"), squeeze_time=0.5)
    r = run_sheet_slip(cfg)["cases"]
    for case in r.values():
        assert case["buckle_mm"] > 5.0
        assert abs(case["sheet_yaw_deg"]) < 0.1
        assert abs(case["sheet_shift_across_mm"]) < 0.3
        assert case["passive_slip_mm"] < 0.3
    json_path, png_path = write_sheet_slip({"cases": r, "config": {}}, tmp_path)
    assert json_path.is_file() and png_path.read_bytes()[:4] == b"\x89PNG"
