import numpy as np

from rotipbot.sim.edge_frames import SimEdgeSetConfig, write_sim_edge_set


def test_simulated_feeding_frames_are_labelled_from_the_sheet_ids(tmp_path):
    """Each recorded frame is a detector window whose labels are the boxes of the sheets the
    simulator puts under the active tip; feeding a sheet past the tip must label its edge."""
    cfg = SimEdgeSetConfig(
        materials=("printer",), episodes=1, speeds_deg_s=(90.0,), n_sheets=3, target=2, every=3
    )
    man = write_sim_edge_set(tmp_path, cfg)
    sim = man["parts"]["sim"]
    assert sim["episodes"][0]["aborted"] is None and sim["episodes"][0]["counted"] == 2
    images = sorted((tmp_path / "images" / "train").glob("sim_printer_90_000_*.png"))
    labels = sorted((tmp_path / "labels" / "train").glob("*.txt"))
    assert len(images) == man["counts"]["train"] == len(labels) > 10
    rows = np.array([[float(v) for v in line.split()] for p in labels for line in p.read_text().splitlines()])
    assert len(rows) >= 2, "the fed sheets' edges are labelled"
    assert set(rows[:, 0]) <= {0.0, 1.0} and np.all((rows[:, 1:] >= 0) & (rows[:, 1:] <= 1))
