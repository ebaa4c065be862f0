"""The UR driver below its API: ur-rtde's own receive interface and dashboard client talking
RTDE and the dashboard's line protocol to a fake controller (``fakes.rtde``, two processes on
the loopback). The control side is a stand-in that writes each servoL set-point into the
fake controller's state, so the pose the driver reads back has crossed the wire."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from typer.testing import CliRunner

rtde_receive = pytest.importorskip("rtde_receive", reason="needs ur-rtde (the hardware extra)")

from fakes.cells import save_plain_rig  # noqa: E402
from fakes.rtde import SAFETY_NORMAL, SAFETY_PROTECTIVE, FakeURController  # noqa: E402

from rotipbot.cli import app  # noqa: E402
from rotipbot.geometry import se3  # noqa: E402
from rotipbot.hardware.interfaces import ProtectiveStopError  # noqa: E402
from rotipbot.hardware.ur import URArm, URConfig, URWrench, pose_to_matrix  # noqa: E402


class WiredControl:
    """ur-rtde's control interface as far as the driver uses it; servoL moves the fake robot."""

    def __init__(self, state) -> None:
        self.state, self.stops, self.kicks = state, 0, 0

    def setWatchdog(self, hz):
        return True

    def kickWatchdog(self):
        self.kicks += 1
        return True

    def servoL(self, pose, *_):
        self.state.pose[:] = list(pose)
        return True

    def speedL(self, *_):
        return True

    def servoStop(self, *_):
        self.stops += 1
        return True

    def speedStop(self, *_):
        return True

    def stopScript(self):
        return True


def wait(cond, timeout=5.0):
    t_end = time.monotonic() + timeout
    while not cond() and time.monotonic() < t_end:
        time.sleep(0.01)
    return cond()


@pytest.fixture
def controller(tmp_path):
    """The fake controller, and a cell file naming its arm (for the CLI)."""
    save_plain_rig(tmp_path)
    doc = {"format": "rotipbot-cell", "version": 1, "rig_calibration": "rig.json"}
    doc["arm"] = {"driver": "ur5e", "host": "127.0.0.1"}
    (tmp_path / "cell.json").write_text(json.dumps(doc))
    with FakeURController(lifetime_s=60.0) as ur:
        ur.cell_file = tmp_path / "cell.json"
        yield ur


@pytest.fixture
def arm(controller):
    receive = rtde_receive.RTDEReceiveInterface("127.0.0.1")
    control = WiredControl(controller.state)
    a = URArm(
        URConfig(host="127.0.0.1", frequency_hz=100.0, max_speed_m_s=0.2), control=control, receive=receive
    )
    a.connect()
    yield controller, control, a
    a.disconnect()
    receive.disconnect()


def test_poses_and_the_wrist_wrench_cross_the_rtde_stream(arm):
    ur, control, a = arm
    start = a.read().pose
    np.testing.assert_allclose(start, pose_to_matrix(ur.state.pose[:]), atol=1e-9)
    target = se3.make(start[:3, :3], start[:3, 3] + [0.02, -0.01, 0.0])
    a.send_pose(target)
    assert wait(a.at_target)  # the set-points went out, the fake moved, the stream brought it back
    np.testing.assert_allclose(a.read().pose[:3, 3], target[:3, 3], atol=1e-4)
    ur.state.force[:] = [0.0, 0.0, -10.0, 0.0, 0.0, 0.0]  # pushing up on the tool, base frame
    w = URWrench(a)
    assert wait(lambda: abs(w.read()[2] - 10.0) < 1e-6)  # E's z points down: +10 N along it
    assert control.kicks > 0 and ur.state.packages.value > 10


def test_a_protective_stop_on_the_wire_ends_streaming_until_released(arm):
    ur, control, a = arm
    ur.state.safety_mode.value = SAFETY_PROTECTIVE
    assert wait(lambda: a.stopped == "protective stop")
    assert control.stops >= 1
    with pytest.raises(ProtectiveStopError, match="protective stop"):
        a.send_pose(a.read().pose)
    # released only by the operator's command, then a fresh connection streams again
    r = CliRunner().invoke(app, ["robot", "unlock", "--cell", str(ur.cell_file)])
    assert r.exit_code == 0 and "protective stop released" in r.output, r.output
    assert ur.state.unlocks.value == 1 and ur.state.safety_mode.value == SAFETY_NORMAL
    assert a.stopped == "protective stop"  # the driver never recovers by itself
    a.disconnect()
    a.connect()
    a.send_pose(a.read().pose)
    assert a.stopped is None


def test_a_dropped_connection_stops_the_arm_and_a_new_connect_reconnects(arm):
    ur, control, a = arm
    ur.drop_connections()
    assert wait(lambda: a.stopped == "the controller's RTDE stream was lost")
    with pytest.raises(ProtectiveStopError, match="RTDE stream was lost"):
        a.send_twist(np.zeros(6))
    a.disconnect()
    a.connect()  # reconnects the receive interface
    assert a.stopped is None and a.is_connected
    ur.state.pose[0] = 0.45
    assert wait(lambda: abs(a.read().pose[0, 3] - 0.45) < 1e-9)


def test_unlock_refuses_an_emergency_stop_and_says_when_there_is_nothing_to_release(controller):
    r = CliRunner().invoke(app, ["robot", "unlock", "--cell", str(controller.cell_file)])
    assert r.exit_code == 0 and "no protective stop to release" in r.output
    controller.state.safety_mode.value = 7  # system emergency stop
    r = CliRunner().invoke(app, ["robot", "unlock", "--cell", str(controller.cell_file)])
    assert r.exit_code == 2 and "teach pendant" in r.output
    assert controller.state.unlocks.value == 0
