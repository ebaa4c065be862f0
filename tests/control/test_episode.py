import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from rotipbot.control.episode import Strategy
from rotipbot.sim.episode import EpisodeConfig, run_contact_trial, run_sim_episode


def test_short_episode_end_to_end():
    """3 printer sheets: two-finger contact, counting stops at the target, the sheets are pinched."""
    r = run_sim_episode(EpisodeConfig(n_sheets=3, target=3, seed=0))
    assert r["aborted"] is None, r["aborted"]
    assert r["two_finger_contact"]
    assert r["counted"] == 3  # the counter stopped the feed at the target
    assert r["grasped"] >= 2 and r["success_rate"] >= 2 / 3  # ground truth from the simulator
    phases = [e["phase"] for e in r["events"]]
    assert phases.index("vision") < phases.index("adjust") < phases.index("feed") < phases.index("grasp")
    assert r["ppm"] > 0 and np.isfinite(r["robot_time_s"])


def test_algorithm_1_reaches_two_finger_contact_from_a_tilted_start():
    """5 deg of vision error tilts the approach; vision alone touches with one finger only."""
    assert run_contact_trial("vision+force+tactile", seed=1)["two_finger"]
    assert not run_contact_trial("vision", seed=1)["two_finger"]


@pytest.mark.slow
def test_continuous_adjustment_keeps_both_tips_in_contact_as_sheets_accumulate():
    """5 plastic sheets with CA: the strategy aborts on lost contact, so finishing means both
    tips stayed on; each counted sheet applied (beta, dx, dz) for that many layers."""
    import math

    r = run_sim_episode(EpisodeConfig(material="plastic", n_sheets=5, target=5, seed=1))
    assert r["aborted"] is None, r["aborted"]
    adj = [e for e in r["events"] if e["what"] == "adjusted"]
    assert [e["layers"] for e in adj] == list(range(1, len(adj) + 1)) and len(adj) == 5
    h, l = 8.0e-5, 0.045  # noqa: E741 - the paper's symbols
    assert adj[-1]["beta_deg"] == pytest.approx(math.degrees(math.asin(5 * h / l)), abs=1e-3)


def test_counting_survives_dropped_tactile_frames():
    r = run_sim_episode(EpisodeConfig(n_sheets=3, target=2, seed=0, drop_tactile=0.3))
    assert r["aborted"] is None and r["counted"] == 2 and r["grasped"] >= 1


@pytest.mark.slow
@pytest.mark.parametrize("material, feeds", [("cotton", True), ("cotton-high-friction", False)])
def test_a_fabric_layer_separates_only_if_the_tip_grips_it_harder_than_the_layer_below(material, feeds):
    """Coulomb (paper Appendix B, Sec. V-D-3): the tip drags the top layer only while its
    friction on it exceeds the layer-on-layer friction (1.0 vs 0.5 for cotton, vs 1.2).
    Given longer than 6 s the high-friction layers creep in together (bench fabrics)."""
    from rotipbot.materials import get_material

    m = get_material(material)
    assert (m.mu_finger > m.mu_sheet) == feeds
    r = run_sim_episode(
        EpisodeConfig(material=material, n_sheets=3, target=1, strategy=Strategy(feed_timeout_s=6.0))
    )
    if feeds:
        assert r["aborted"] is None and r["counted"] == 1 and r["grasped"] == 1
    else:
        assert r["aborted"]["phase"] == "feed" and r["counted"] == 0 and r["fed_at_s"] == []


@pytest.mark.slow
def test_wrinkled_paper_does_not_buckle_into_the_gap():
    """The paper's second failure case: wrinkles along the feed direction make the page 55x
    stiffer in bending; the tip slips on it and nothing is fed."""
    r = run_sim_episode(
        EpisodeConfig(
            material="printer-wrinkled", n_sheets=3, target=1, strategy=Strategy(feed_timeout_s=6.0)
        )
    )
    assert r["aborted"]["phase"] == "feed" and r["counted"] == 0 and r["fed_at_s"] == []


@pytest.mark.parametrize(
    "fault, value, phase",
    [("occlude_marker", True, "vision"), ("stall_tip", True, "feed"), ("drop_tactile", 1.0, "feed")],
)
def test_faults_end_in_a_clean_abort_with_the_reason(fault, value, phase):
    r = run_sim_episode(
        EpisodeConfig(n_sheets=2, target=2, strategy=Strategy(feed_timeout_s=5.0), **{fault: value})
    )
    assert r["aborted"] is not None and r["aborted"]["phase"] == phase
    assert r["aborted"]["reason"]
    if fault == "stall_tip":
        assert r["aborted"]["reason"].startswith("stalled tip")
    assert r["success_rate"] == 0.0 or r["grasped"] < 2


@pytest.mark.slow
def test_episode_log_is_a_readable_mcap_file(tmp_path):
    pytest.importorskip("mcap")
    from mcap.reader import make_reader

    path = tmp_path / "ep.mcap"
    run_sim_episode(EpisodeConfig(n_sheets=2, target=1, seed=0), log_path=path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        topics = {c.topic for c in reader.get_summary().channels.values()}
        n = reader.get_summary().statistics.message_count
    assert {"/arm/pose", "/wrench", "/gripper", "/tactile/active/image", "/camera/rgb", "/events"} <= topics
    assert n > 100


def test_episode_with_learned_segmentation_in_the_loop():
    """Contact areas and planes from the simulated sensor's images through the shipped DeepLabV3+."""
    r = run_sim_episode(EpisodeConfig(n_sheets=2, target=1, seed=0, perception="learned-contact"))
    assert r["aborted"] is None, r["aborted"]
    assert r["two_finger_contact"] and r["counted"] == 1
