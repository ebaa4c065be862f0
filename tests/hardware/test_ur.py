import time

import numpy as np
import pytest
from fakes.ur import FakeUR

from rotipbot.exceptions import InvalidInputError, InvalidPoseError
from rotipbot.geometry import rotation_about, se3
from rotipbot.hardware.interfaces import ProtectiveStopError
from rotipbot.hardware.ur import URArm, URConfig, URWrench, matrix_to_pose, pose_to_matrix


@pytest.fixture
def arm():
    fake = FakeUR()
    a = URArm(URConfig(host="fake", frequency_hz=250.0, max_speed_m_s=0.1), control=fake, receive=fake)
    a.connect()
    yield fake, a
    a.disconnect()


def wait(cond, timeout=3.0):
    t_end = time.monotonic() + timeout
    while not cond() and time.monotonic() < t_end:
        time.sleep(0.005)
    return cond()


def test_pose_conversions_round_trip():
    T = se3.make(rotation_about("x", 2.0) @ rotation_about("z", 0.3), [0.4, -0.1, 0.2])
    np.testing.assert_allclose(pose_to_matrix(matrix_to_pose(T)), T, atol=1e-12)


def test_poses_stream_within_the_speed_cap_and_arrive(arm):
    fake, a = arm
    start = a.read().pose
    target = se3.make(start[:3, :3], start[:3, 3] + [0.03, 0.0, -0.02])
    t0 = time.monotonic()
    a.send_pose(target)
    assert wait(a.at_target)
    took = time.monotonic() - t0
    steps = np.diff(np.array([c[:3] for c in fake.servo_calls]), axis=0)
    assert np.linalg.norm(steps, axis=1).max() <= 0.1 / 250.0 + 1e-12  # never more than one cycle of the cap
    assert took >= np.linalg.norm([0.03, 0.02]) / 0.1 * 0.9  # so the move takes its time
    assert fake.watchdog_kicks > 10


def test_a_twist_stops_by_itself_without_a_new_one(arm):
    fake, a = arm
    a.send_twist(np.array([0.5, 0, 0, 0, 0, 0]))  # capped at 0.1 m/s
    assert wait(lambda: fake.speed_calls > 3)
    assert np.linalg.norm(fake.twist[:3]) == pytest.approx(0.1)
    assert wait(lambda: not fake.twist.any(), timeout=1.0)  # the dead-man: 0.1 s without a command


def test_a_protective_stop_ends_streaming_and_every_later_command(arm):
    fake, a = arm
    a.send_twist(np.array([0.05, 0, 0, 0, 0, 0]))
    fake.safety_mode = 3
    assert wait(lambda: a.read().protective_stop)
    assert a.protective_stopped and not fake.twist.any()
    fake.safety_mode = 1  # it does not recover by itself: an operator does
    with pytest.raises(ProtectiveStopError, match="protective stop"):
        a.send_pose(a.read().pose)


def test_a_wrist_force_above_the_limit_stops_the_arm(arm):
    fake, a = arm
    fake.force = np.array([0.0, 0.0, 95.0, 0, 0, 0])
    assert wait(lambda: a.stopped is not None)
    assert "95 N" in a.stopped
    with pytest.raises(ProtectiveStopError):
        a.send_twist(np.zeros(6))


def test_unreachable_and_malformed_commands_are_refused(arm):
    fake, a = arm
    with pytest.raises(InvalidPoseError, match="workspace"):
        a.send_pose(se3.make(p=[1.2, 0.0, 0.3]))
    with pytest.raises(InvalidPoseError, match="workspace"):
        a.send_pose(se3.make(p=[0.05, 0.0, 0.3]))  # inside the base's core
    with pytest.raises(InvalidPoseError, match="finite"):
        a.send_pose(np.full((4, 4), np.nan))
    with pytest.raises(InvalidInputError, match="twist"):
        a.send_twist(np.array([np.inf, 0, 0, 0, 0, 0]))
    with pytest.raises(InvalidInputError, match="150 N"):
        URConfig(host="x", max_force_n=200.0)


def test_the_wrench_is_turned_into_the_end_effector_frame(arm):
    fake, a = arm
    fake.force = np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0])  # pushing up along the base's z
    w = URWrench(a).read()
    R = a.read().pose[:3, :3]  # the tool points down (rx = pi)
    np.testing.assert_allclose(R @ w[:3], [0.0, 0.0, 5.0], atol=1e-9)
    assert w[2] == pytest.approx(-5.0)
