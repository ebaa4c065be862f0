from rotipbot.experiments.squeeze import SqueezeConfig, squeeze_force


def test_corner_bisector_needs_less_force_than_centre():
    """Appendix B: the force scales with the bending width, smallest along a corner's bisector."""
    cfg = SqueezeConfig(squeeze_time=0.5)
    centre = squeeze_force(cfg, "centre")
    corner = squeeze_force(cfg, "corner")
    assert corner["mean_force_n"] < 0.7 * centre["mean_force_n"]
    assert len(corner["time_s"]) == len(corner["force_n"]) > 10
