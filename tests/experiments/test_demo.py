import os

os.environ.setdefault("MUJOCO_GL", "egl")

from rotipbot.experiments.demo import run_demo  # noqa: E402
from rotipbot.sim.episode import EpisodeConfig  # noqa: E402


def test_demo_writes_what_it_lists(tmp_path):
    res = run_demo(tmp_path, EpisodeConfig(n_sheets=2, target=1), log=False)
    assert "log" not in res["files"]
    assert all(os.path.isfile(p) for p in res["files"].values())
    assert {"video", "tactile_strip"} <= set(res["files"]) and (tmp_path / "report.md").is_file()
    # the cell's constants as a lab would keep them: a valid rig file the strategy can load
    from rotipbot.hardware import load_rig_calibration
    from rotipbot.sim.cell import CAMERA_OFFSET

    cal = load_rig_calibration(res["files"]["rig_calibration"])
    assert cal.T_E_camera[:3, 3].tolist() == CAMERA_OFFSET.tolist() and cal.tactile_sensor == "rotip_default"
    assert (
        res["environment"]["versions"]["mujoco"]
        and "perception: oracle" in (tmp_path / "report.md").read_text()
    )
