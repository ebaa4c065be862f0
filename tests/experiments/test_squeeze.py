import pytest

from rotipbot.exceptions import InvalidInputError
from rotipbot.experiments.squeeze import SqueezeConfig, run_squeeze, squeeze_force


def test_corner_bisector_needs_less_force_than_centre():
    """Appendix B: the force scales with the bending width, smallest along a corner's bisector."""
    cfg = SqueezeConfig(squeeze_time=0.5)
    centre = squeeze_force(cfg, "centre")
    corner = squeeze_force(cfg, "corner")
    assert corner["mean_force_n"] < 0.7 * centre["mean_force_n"]
    assert len(corner["time_s"]) == len(corner["force_n"]) > 10


def test_an_unknown_sheet_model_is_named():
    with pytest.raises(InvalidInputError, match="sheet model 'cloth'"):
        SqueezeConfig(sheet="cloth")


def test_the_3d_study_reports_the_strip_beside_it_for_the_same_locations():
    cfg = SqueezeConfig(
        locations=("corner_edge",), sheet="3d", fine=0.012, squeeze_time=0.4, feed_sheets=2, feed_time=0.2
    )
    r = run_squeeze(cfg)
    assert r["sheet"] == "3d"
    assert set(r["strip_mean_force_n"]) == set(r["mean_force_n"]) == {"corner_edge"}
    trace = r["traces"]["corner_edge"]
    assert len(trace["time_s"]) == len(trace["force_n"]) == len(trace["contact_height_m"]) > 10
    assert trace["vertices"] > 50
    assert 0.0 < r["mean_force_n"]["corner_edge"] <= r["max_force_n"]["corner_edge"]
    # the table's share: mu_table = 0.1 under the tip's 4 N press, below the whole force
    assert 0.36 < r["table_friction_n"]["corner_edge"] < min(0.44, r["mean_force_n"]["corner_edge"])


def test_on_the_3d_sheet_the_centre_is_hardest_to_squeeze_then_the_edge_then_the_corners():
    """Fig. 7's order of the mean force, on a reduced configuration of the bench: a mesh 1.5x
    coarser than the bench's and a 0.25 s squeeze (its steady 70 ms after the spin-up gives the
    6 mm bench's mean forces within 7 %), about a minute.
    The strip cannot show it (it bends the same width at the centre and at an edge)."""
    cfg = SqueezeConfig(sheet="3d", fine=0.006, squeeze_time=0.25)
    mean = {loc: squeeze_force(cfg, loc)["mean_force_n"] for loc in cfg.locations}
    assert mean["centre"] > mean["edge"] > max(mean["corner_edge"], mean["corner"])
    assert mean["corner"] < 0.85 * mean["centre"]


def test_a_press_that_is_not_a_force_is_named():
    with pytest.raises(InvalidInputError, match="normal_force"):
        SqueezeConfig(normal_force=float("nan"))
    with pytest.raises(InvalidInputError, match="normal_force"):
        SqueezeConfig(normal_force=0.0)
