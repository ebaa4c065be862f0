import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip("pymodbus")
pytest.importorskip("dynamixel_sdk")
pytest.importorskip(
    "pyrealsense2", reason="needs pyrealsense2 and Debian's libusb-1.0-0", exc_type=ImportError
)

from fakes.cells import save_plain_rig  # noqa: E402
from fakes.dynamixel import FakeDynamixelBus  # noqa: E402
from fakes.robotiq import FakeRobotiqServer, GripperModel  # noqa: E402

from rotipbot.cli import app  # noqa: E402
from rotipbot.hardware.cell import CellFileError, check_cell, load_cell  # noqa: E402
from rotipbot.hardware.realsense import write_recording  # noqa: E402


def write_cell(folder, gripper_port, motor_port, **extra):
    save_plain_rig(folder)
    out = cv2.VideoWriter(str(folder / "tip.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (640, 480))
    for k in range(40):
        out.write(np.full((480, 640, 3), 90 + k % 3, np.uint8))
    out.release()
    cam = {"driver": "rotip-camera", "source": "tip.avi", "reference_frames": 3}
    depth = np.full((480, 640), 0.25, np.float32)
    K = np.array([[615.0, 0, 320], [0, 615.0, 240], [0, 0, 1]])
    write_recording(folder / "d435.db3", [(np.full((480, 640, 3), 120, np.uint8), depth)] * 3, K)
    doc = {
        "format": "rotipbot-cell",
        "version": 1,
        "rig_calibration": "rig.json",
        "gripper": {"driver": "robotiq-2f85", "host": "127.0.0.1", "tcp_port": gripper_port},
        "tip_motors": {"driver": "dynamixel", "port": motor_port},
        "tactile": {"active": cam, "passive": cam},
        "camera": {"driver": "realsense-d435", "playback": "d435.db3", "real_time": False},
        **extra,
    }
    (folder / "cell.json").write_text(json.dumps(doc))
    return folder / "cell.json"


def test_robot_check_reports_each_device_of_a_cell(tmp_path):
    with FakeRobotiqServer(GripperModel()) as grip, FakeDynamixelBus() as bus:
        path = write_cell(tmp_path, grip.port, bus.path)
        rows = {r["device"]: r for r in check_cell(load_cell(path))}
        assert {
            rows[d]["status"]
            for d in ("gripper", "motor.active", "motor.passive", "tactile.active", "tactile.passive")
        } == {"ok"}
        assert (
            "reference yes" in rows["tactile.active"]["detail"] and "width=0.085" in rows["gripper"]["detail"]
        )
        assert rows["camera"]["status"] == "ok" and "depth median 0.250 m" in rows["camera"]["detail"]
        r = CliRunner().invoke(app, ["robot", "check", "--cell", str(path)])
        assert r.exit_code == 0 and "motor.passive" in r.output and "camera" in r.output  # every device works
    # the devices are gone: each is reported, none crashes the check
    rows = {r["device"]: r for r in check_cell(load_cell(path))}
    assert rows["gripper"]["status"] == "error" and "cannot reach" in rows["gripper"]["detail"]
    assert rows["motor.active"]["status"] == "error"
    r = CliRunner().invoke(app, ["robot", "check", "--cell", str(path)])
    assert r.exit_code == 1  # not every device works


def test_bad_cell_files_are_named(tmp_path):
    path = write_cell(tmp_path, 1, "/dev/null", lidar={"driver": "x"})
    with pytest.raises(CellFileError, match="unknown entries \\['lidar'\\]"):
        load_cell(path)
    doc = json.loads(path.read_text())
    doc.pop("lidar")
    doc["gripper"]["speed"] = 3
    path.write_text(json.dumps(doc))
    with pytest.raises(CellFileError, match="unknown settings \\['speed'\\]"):
        check_cell(load_cell(path))
    doc["gripper"].pop("speed")
    doc["tactile"].pop("passive")
    path.write_text(json.dumps(doc))
    with pytest.raises(CellFileError, match="fingers"):
        load_cell(path)
