"""The feed's dependence on the press, in the simulated cell."""

import pytest

from rotipbot.experiments.feed_force import FeedForceConfig, run_feed_force
from rotipbot.materials import get_material
from rotipbot.sim.cell import TipSpec


@pytest.mark.slow
def test_a_lighter_press_feeds_slower_and_each_fed_sheet_unloads_the_tip_by_its_thickness():
    """In 8 s at 4 N five or more printer sheets feed, at 0.5 N at most two; with the pose held,
    the active tip loses about stiffness x thickness (2000 N/m x 0.1 mm = 0.2 N) per sheet fed."""
    result = run_feed_force(FeedForceConfig(forces=(4.0, 0.5)))
    fed = {r["force_n"]: len(r["fed_at_s"]) for r in result["runs"]}
    assert fed[4.0] >= 5 and fed[0.5] <= 2
    expected = TipSpec().stiffness * get_material("printer").thickness
    assert 0.5 * expected < result["unloading_n_per_sheet"] < 2.0 * expected
