"""`rotipbot robot run --dry-run` end to end: the real drivers of the tip motors (a Protocol
2.0 fake on a pseudo-terminal), the tip cameras (video files of a free tip) and the RGB-D
camera (a RealSense recording of the simulated stack from the first look pose), the
simulator's arm, wrist and gripper in real time, the strategy behind the safety
supervisor. The real tips touch nothing while the simulated ones reach the stack, so the
episode must find the marker, approach, and be stopped in the adjustment by the wrist-force
limit, leaving both tips holding."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip("dynamixel_sdk")
pytest.importorskip(
    "pyrealsense2", reason="needs pyrealsense2 and Debian's libusb-1.0-0", exc_type=ImportError
)

from fakes.dynamixel import FakeDynamixelBus  # noqa: E402

from rotipbot.cli import app  # noqa: E402
from rotipbot.hardware.realsense import write_recording  # noqa: E402
from rotipbot.hardware.ur import matrix_to_pose  # noqa: E402
from rotipbot.sim.episode import EpisodeConfig, build_episode  # noqa: E402
from rotipbot.sim.scenarios import sim_calibration  # noqa: E402


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """What the real sensors of the simulated cell would have recorded."""
    folder = tmp_path_factory.mktemp("cell")
    rig, _, views = build_episode(EpisodeConfig(material="printer"), lambda e: None)
    try:
        rig.arm.send_pose(views[0])
        for _ in range(2000):
            if rig.arm.at_target():
                break
            rig.clock.sleep(0.01)
        frame = rig.camera.read()
        write_recording(folder / "d435.db3", [(frame.rgb, frame.depth)] * 30, frame.K)
        sim_calibration(rig.cell).save(folder / "rig.json")
        free = rig.tactile["active"].reference
        out = cv2.VideoWriter(str(folder / "tip.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (640, 480))
        for _ in range(30 * 40):  # 40 s: longer than the episode, which then sees a live stream
            out.write(np.ascontiguousarray(free[:, :, ::-1]))
        out.release()
    finally:
        rig.close()
    return folder, [matrix_to_pose(T) for T in views]


def write_cell(folder, motor_port, look_poses):
    cam = {"driver": "rotip-camera", "source": "tip.avi", "reference_frames": 3}
    doc = {
        "format": "rotipbot-cell",
        "version": 1,
        "rig_calibration": "rig.json",
        "tip_motors": {"driver": "dynamixel", "port": motor_port},
        "tactile": {"active": cam, "passive": cam},
        "camera": {"driver": "realsense-d435", "playback": "d435.db3", "real_time": False},
        "look_poses": look_poses,
    }
    (folder / "cell.json").write_text(json.dumps(doc))
    return folder / "cell.json"


def test_a_dry_run_finds_the_marker_approaches_and_is_stopped_by_the_wrist_limit(recorded, tmp_path):
    folder, views = recorded
    with FakeDynamixelBus() as bus:
        cell = write_cell(folder, bus.path, views)
        r = CliRunner().invoke(
            app,
            ["robot", "run", "--cell", str(cell), "--dry-run", "--target", "2", "--out", str(tmp_path)],
        )
        held = [bus.servos[i].table[11] for i in (1, 2)]  # operating mode after the run
    assert r.exit_code == 1, r.output
    out = json.loads((tmp_path / "run.json").read_text())
    whats = [(e["phase"], e["what"]) for e in out["events"]]
    assert ("vision", "marker") in whats  # the recorded frame's marker, through the real driver
    assert out["aborted"]["phase"] == "adjust", out["aborted"]
    # the tips saw nothing, so the simulated arm went on down into the stack until the supervisor stopped it
    assert "wrist wrench: wrist force" in out["aborted"]["reason"]
    assert out["aborted"]["reason"].endswith("over the 60.0 N limit")
    assert ("adjust", "contact") not in whats
    assert out["aborted"]["unsafe"] == []
    assert held == [4, 4]  # both tips hold their angle (extended-position mode)
    assert out["dry_run"] and "shipped" in out["perception"]
    assert (tmp_path / "run.mcap").stat().st_size > 10_000  # the streams were logged


def test_a_cell_without_look_poses_or_devices_is_refused_before_anything_moves(recorded, tmp_path):
    folder, views = recorded
    cell = write_cell(folder, "/dev/null", [])
    r = CliRunner().invoke(app, ["robot", "run", "--cell", str(cell), "--out", str(tmp_path)])
    assert r.exit_code == 2 and "look_poses" in r.output
    cell = write_cell(folder, "/dev/null", views)
    r = CliRunner().invoke(app, ["robot", "run", "--cell", str(cell), "--out", str(tmp_path)])
    assert r.exit_code == 2 and "the cell has no arm, wrench, gripper" in r.output, r.output
    doc = json.loads(cell.read_text())
    doc["safety"] = {"max_speed_m_s": -1}
    cell.write_text(json.dumps(doc))
    r = CliRunner().invoke(app, ["robot", "run", "--cell", str(cell), "--out", str(tmp_path)])
    assert r.exit_code == 2 and "max_speed_m_s must be a positive number" in r.output, r.output
