import numpy as np
import pytest

from rotipbot.sim.edge_frames import SimEdgeSetConfig, write_sim_edge_set


@pytest.mark.slow
def test_simulated_feeding_frames_are_labelled_from_the_sheet_ids(tmp_path, monkeypatch):
    """Each recorded frame is a detector window whose labels are the boxes of the sheets the
    simulator puts under the active tip; feeding a sheet past the tip must label its edge.
    A second call keeps the written episode instead of simulating it again."""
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
    from rotipbot.sim import edge_frames

    monkeypatch.setattr(edge_frames, "run_sim_episode", lambda *a, **k: pytest.fail("simulated again"))
    assert write_sim_edge_set(tmp_path, cfg)["counts"] == man["counts"]


@pytest.mark.slow
def test_feeding_set_labels_contact_and_sheet_ends_and_resumes(tmp_path, monkeypatch):
    """Every sample has its frame, its sensor's reference, the contact and the sheets' ends;
    the ends lie inside the (slightly widened) contact, the fed sheet's end is labelled in
    some frames, the drawn look differs from the sensor's own, and a second call keeps
    what is written instead of simulating again."""
    import cv2

    from rotipbot.sim import edge_frames
    from rotipbot.sim.edge_frames import FeedingSetConfig, write_feeding_set

    cfg = FeedingSetConfig(
        materials=("printer",), speeds_deg_s=(90.0,), tilts_deg=(0.0,), n_sheets=3, target=1, every=6
    )
    man = write_feeding_set(tmp_path, cfg)
    names = sorted(p.name for p in (tmp_path / "train" / "images").glob("*.png"))
    assert len(names) == man["counts"]["train"] > 10 and man["episodes"][0]["counted"] == 1
    ends = 0
    for sub in ("references", "masks", "edges"):
        assert sorted(p.name for p in (tmp_path / "train" / sub).glob("*.png")) == names
    for n in names:
        m = cv2.imread(str(tmp_path / "train" / "masks" / n), cv2.IMREAD_GRAYSCALE) > 127
        e = cv2.imread(str(tmp_path / "train" / "edges" / n), cv2.IMREAD_GRAYSCALE) > 127
        assert not (e & ~cv2.dilate(m.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)).any()
        ends += int(e.any())
    assert ends >= 2
    own, drawn = (cv2.imread(str(tmp_path / "train" / "references" / names[k])) for k in (0, -1))
    assert np.abs(own.astype(float) - drawn.astype(float)).mean() > 3.0

    def no_simulation(*_a, **_k):
        raise AssertionError("a written episode was simulated again")

    monkeypatch.setattr(edge_frames, "run_sim_episode", no_simulation)
    assert write_feeding_set(tmp_path, cfg)["counts"] == man["counts"]


def test_a_simulated_edge_set_that_cannot_run_is_refused_before_any_episode():
    from rotipbot.exceptions import InvalidInputError

    for bad in (dict(n_sheets=4, target=5), dict(episodes=0), dict(every=0), dict(val_fraction=1.0)):
        with pytest.raises(InvalidInputError):
            SimEdgeSetConfig(**bad)
