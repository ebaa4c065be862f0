"""The UR driver below its API: ur-rtde's own receive and control interfaces and dashboard
client talking RTDE, the script upload and the dashboard's line protocol to a fake controller
(``fakes.rtde``, processes on the loopback) that plays the control script's part, so every
set-point the driver streams and every pose it reads back has crossed the wire."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from typer.testing import CliRunner

rtde_receive = pytest.importorskip("rtde_receive", reason="needs ur-rtde (the hardware extra)")
pytest.importorskip("rtde_control", reason="needs ur-rtde (the hardware extra)")

from fakes.cells import save_plain_rig  # noqa: E402
from fakes.rtde import (  # noqa: E402
    SAFETY_NORMAL,
    SAFETY_PROTECTIVE,
    SERVOL,
    SPEED_STOP,
    SPEEDL,
    STOP_SCRIPT,
    FakeURController,
)
from fakes.scripted import K_TIP, World, make_episode, run_from_vision_estimate  # noqa: E402

from rotipbot.cli import app  # noqa: E402
from rotipbot.geometry import se3  # noqa: E402
from rotipbot.hardware.interfaces import ProtectiveStopError  # noqa: E402
from rotipbot.hardware.ur import (  # noqa: E402
    URArm,
    URConfig,
    URWrench,
    matrix_to_pose,
    pose_to_matrix,
)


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
    a = URArm(URConfig(host="127.0.0.1", frequency_hz=100.0, max_speed_m_s=0.2), receive=receive)
    a.connect()  # the driver makes ur-rtde's control interface, which uploads its script
    assert controller.state.program_running.value == 1
    yield controller, a
    a.disconnect()
    receive.disconnect()


def test_poses_and_the_wrist_wrench_cross_the_rtde_stream(arm):
    ur, a = arm
    start = a.read().pose
    np.testing.assert_allclose(start, pose_to_matrix(ur.state.pose[:]), atol=1e-9)
    target = se3.make(start[:3, :3], start[:3, 3] + [0.02, -0.01, 0.0])
    a.send_pose(target)
    assert wait(a.at_target)  # the set-points went out, the fake moved, the stream brought it back
    np.testing.assert_allclose(a.read().pose[:3, 3], target[:3, 3], atol=1e-4)
    ur.state.force[:] = [0.0, 0.0, -10.0, 0.0, 0.0, 0.0]  # pushing up on the tool, base frame
    w = URWrench(a)
    assert wait(lambda: abs(w.read()[2] - 10.0) < 1e-6)  # E's z points down: +10 N along it
    assert ur.state.commands[SERVOL] > 10 and ur.state.packages.value > 10


def test_a_twist_moves_the_arm_at_its_speed_and_the_dead_man_stops_it(arm):
    ur, a = arm
    x0 = a.read().pose[0, 3]
    a.send_twist(np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0]))
    time.sleep(0.05)  # no new twist: the driver's 0.1 s dead-man sends speedStop
    assert wait(lambda: ur.state.commands[SPEED_STOP] > 0)
    assert ur.state.commands[SPEEDL] > 0
    time.sleep(0.05)  # the stream's next packages carry the stopped pose
    moved = a.read().pose[0, 3] - x0
    assert 0.0 < moved < 0.05 * 0.3  # at most 0.3 s at 5 cm/s, and it did move
    time.sleep(0.2)
    assert a.read().pose[0, 3] - x0 == pytest.approx(moved, abs=1e-9)  # and it stays stopped


def test_disconnect_ends_the_control_script_and_connect_uploads_it_again(arm):
    ur, a = arm
    a.disconnect()
    assert ur.state.commands[STOP_SCRIPT] == 1 and ur.state.program_running.value == 0
    a.connect()
    assert ur.state.program_running.value == 1
    start = a.read().pose
    target = se3.make(start[:3, :3], start[:3, 3] + [0.0, 0.01, 0.0])
    a.send_pose(target)
    assert wait(a.at_target)


def test_a_protective_stop_on_the_wire_ends_streaming_until_released(arm):
    ur, a = arm
    a.send_pose(a.read().pose)
    ur.state.safety_mode.value = SAFETY_PROTECTIVE
    assert wait(lambda: a.stopped == "protective stop")
    sent = ur.state.commands[SERVOL]
    time.sleep(0.1)
    assert ur.state.commands[SERVOL] == sent  # no set-point streams while stopped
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
    ur, a = arm
    ur.drop_streams()  # the receive interface's stream is cut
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


class ControllerWorld(World):
    """The scripted stack under the fake controller's TCP, in wall time: the tips press,
    the images and the wrist force follow wherever the streamed set-points took the TCP."""

    def __init__(self, model, state) -> None:
        self.state, self.t0 = state, time.monotonic()
        super().__init__(model)

    @property
    def T(self):
        return pose_to_matrix(self.state.tcp_pose())

    @T.setter
    def T(self, value) -> None:  # the arm standing where it was left, before the episode
        self.state.pose[:] = list(matrix_to_pose(value))

    @property
    def t(self) -> float:
        return time.monotonic() - self.t0

    @t.setter
    def t(self, value: float) -> None:  # wall time runs by itself
        pass

    def step(self, dt: float) -> None:
        time.sleep(dt)
        super().step(dt)
        f_W = self.normal * K_TIP * (self.penetration("active") + self.penetration("passive"))
        self.state.force[:3] = list(f_W + self.T[:3, :3] @ [0.3, 0.3, 0.3])  # base-frame axes, a tool bias


class DriverWorld(ControllerWorld):
    """... and the tips spin as the Dynamixel drivers read their (fake) servos back."""

    def __init__(self, model, state, motors: dict) -> None:
        super().__init__(model, state)
        self.motors = motors
        self.spin0 = {n: m.read().angle for n, m in motors.items()}

    def step(self, dt: float) -> None:
        super().step(dt)
        for n, m in self.motors.items():
            s = m.read()
            self.spin[n], self.omega[n] = s.angle - self.spin0[n], s.velocity


def test_a_whole_episode_runs_on_the_ur_robotiq_and_dynamixel_drivers(controller, model):
    """Algorithm 1, the press, the feed with its adjustments and the grasp, every motion
    streamed by the UR driver over RTDE to the controller (twists by speedL, poses by
    servoL), the press on the wrist force it reads back, the tips spun and held by the
    Dynamixel driver over Protocol 2.0 and the grasp by the Robotiq driver over Modbus TCP,
    on the scripted stack: the same phases and count as on the scripted devices, the jaws
    stopped on the fed sheets."""
    pytest.importorskip("pymodbus")
    pytest.importorskip("dynamixel_sdk")
    from fakes.dynamixel import FakeDynamixelBus
    from fakes.robotiq import FakeRobotiqServer, GripperModel

    from rotipbot.hardware.dynamixel import DynamixelBus, DynamixelConfig, DynamixelTipMotor
    from rotipbot.hardware.robotiq import Calibration, RobotiqConfig, RobotiqGripper

    receive = rtde_receive.RTDEReceiveInterface("127.0.0.1")
    arm = URArm(URConfig(host="127.0.0.1", frequency_hz=125.0), receive=receive)
    jaws = GripperModel(object_at=Calibration().count(0.040))  # the fed sheets stop the jaws at 40 mm
    with FakeRobotiqServer(jaws) as server, FakeDynamixelBus() as bus_fake:
        bus = DynamixelBus(
            DynamixelConfig(port=bus_fake.path, retries=10)
        )  # a loaded CI machine is slow to answer
        motors = {n: DynamixelTipMotor(bus, n) for n in ("active", "passive")}
        gripper = RobotiqGripper(
            RobotiqConfig(host="127.0.0.1", tcp_port=server.port, timeout_s=0.5, stale_after_s=2.0)
        )  # the fake server's thread may wait its turn for a while on a loaded CI machine
        devices = [arm, gripper, *motors.values()]
        for d in devices:
            d.connect()
        try:
            world = DriverWorld(model, controller.state, motors)
            world, ep = make_episode(model, target=3, world=world, arm=arm)  # its clock: wall time
            ep.rig.gripper, ep.rig.motors, ep.rig.wrench = gripper, motors, URWrench(arm)
            out = run_from_vision_estimate(world, ep)
        finally:
            for d in devices:
                d.disconnect()
            receive.disconnect()
    assert out["aborted"] is None, out
    assert out["counted"] == 3
    assert out["phases"][:2] == ["adjust:contact", "adjust:pressed"] and out["phases"][-1] == "grasp:closed"
    pressed = next(e for e in ep.log.events if e["what"] == "pressed")["wrist_force"]
    assert 8.0 <= pressed < 9.5  # 2 x 4 N, read through the driver's pose of the pressed TCP
    assert min(world.penetration("active"), world.penetration("passive")) > 1e-3
    s = controller.state.commands
    assert s[SPEEDL] > 10 and s[SERVOL] > 10  # the approach by twists, the press and CA by poses
    spun = world.spin["active"]
    assert abs(spun) > 2.0 and abs(world.spin["passive"]) < 0.01  # the active tip rolled, the passive held
    closed = next(e for e in ep.log.events if e["what"] == "closed")["width_mm"]
    assert closed == pytest.approx(40.0, abs=1.0) and jaws.obj == 2  # stopped on the sheets, closing
