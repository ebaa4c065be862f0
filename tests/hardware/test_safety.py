"""The safety supervisor on the scripted cell: each fault injected into one device's stream
or command ends the episode with the supervisor's named reason, and leaves the arm still
and both tips holding."""

from __future__ import annotations

import time

import numpy as np
import pytest
from fakes.scripted import make_episode

from rotipbot.control.episode import Episode, OperatorStop
from rotipbot.exceptions import InvalidInputError, RotipbotError
from rotipbot.geometry import se3
from rotipbot.hardware.interfaces import ArmState
from rotipbot.hardware.safety import RefusedCommandError, SafetyLimits, safe_stop, supervise


def supervised(model, limits=SafetyLimits(), target=3):
    world, plain = make_episode(model, target=target)
    ep = Episode(supervise(plain.rig, limits), plain.perception, target=target, model=model)
    return world, plain.rig, ep


def run(world, ep):
    start = se3.make(world.T[:3, :3], [0.45, 0.0, ep.model.membrane.radius + 0.002])
    return ep.run_from_target(start, sheet_thickness=1e-4)


def assert_left_safe(world, out):
    assert out["aborted"]["unsafe"] == []
    assert np.all(world.twist == 0.0)  # the arm is still
    assert world.omega == {"active": 0.0, "passive": 0.0}  # both tips hold


def test_the_supervised_episode_runs_as_the_plain_one(model):
    world, _, ep = supervised(model)
    out = run(world, ep)
    assert out["aborted"] is None and out["counted"] == 3 and out["lifted"]


def after(world, t_feed_s, value, then):
    """``then`` once the feed has run ``t_feed_s``, ``value`` before."""

    def call(*a, **k):
        late = world.feed_t0 is not None and world.t > world.feed_t0 + t_feed_s
        return then(*a, **k) if late else value(*a, **k)

    return call


def after_calls(n, value, then):
    """``then`` from the ``n``-th call on, ``value`` before."""
    calls = [0]

    def call(*a, **k):
        calls[0] += 1
        return then(*a, **k) if calls[0] >= n else value(*a, **k)

    return call


def lost(what):
    def fail(*_a, **_k):
        raise RotipbotError(f"{what} did not answer")

    return fail


@pytest.mark.parametrize(
    "device, phase, reason",
    [
        ("gripper", "grasp", "gripper: stream lost (gripper did not answer)"),
        ("motor", "feed", "tip motor (active): stream lost (motor did not answer)"),
        ("tactile", "feed", "tactile camera (active): stream lost (camera did not answer)"),
        ("arm", "feed", "arm: stream lost (arm did not answer)"),
        ("wrench", "adjust", "wrist wrench: stream lost (wrench did not answer)"),
    ],
)
def test_a_stream_that_fails_stops_the_cell_by_name_in_its_phase(model, device, phase, reason):
    world, rig, ep = supervised(model)
    dev = {
        "gripper": rig.gripper,
        "motor": rig.motors["active"],
        "tactile": rig.tactile["active"],
        "wrench": rig.wrench,
        "arm": rig.arm,
    }[device]
    fail = lost(device if device != "tactile" else "camera")
    # the wrist is read only while pressing: fail it on its third read, the rest mid-feed
    dev.read = after_calls(3, dev.read, fail) if device == "wrench" else after(world, 0.3, dev.read, fail)
    out = run(world, ep)
    assert out["aborted"]["reason"] == f"safety stop: {reason}", out["aborted"]
    assert out["aborted"]["phase"] == phase
    assert_left_safe(world, out)


def test_a_slow_read_trips_the_stream_watchdog(model):
    world, rig, ep = supervised(model, SafetyLimits(stream_timeout_s=0.05))
    read = rig.motors["active"].read
    rig.motors["active"].read = after(world, 0.3, read, lambda: (time.sleep(0.1), read())[1])
    out = run(world, ep)
    assert out["aborted"]["phase"] == "feed"
    assert out["aborted"]["reason"].startswith("safety stop: tip motor (active): a read took 0.1")
    assert out["aborted"]["reason"].endswith("(watchdog 0.05 s)")
    assert_left_safe(world, out)


def test_a_protective_stop_reported_by_the_arm_ends_the_episode(model):
    world, rig, ep = supervised(model)
    read = rig.arm.read
    rig.arm.read = after(world, 0.5, read, lambda: ArmState(read().pose, np.zeros(6), True))
    out = run(world, ep)
    assert out["aborted"]["phase"] == "feed"
    assert out["aborted"]["reason"] == (
        "safety stop: arm: the controller reports a protective or emergency stop"
    )
    assert world.omega["active"] == 0.0  # the tips still hold though the arm refuses commands


def test_a_wrist_force_over_the_limit_stops_the_press(model):
    # the press goes on to 2 x 4 N at the wrist: over a 5 N limit
    world, _, ep = supervised(model, SafetyLimits(max_wrist_force_n=5.0))
    out = run(world, ep)
    assert out["aborted"]["phase"] == "adjust"
    assert out["aborted"]["reason"].startswith("safety stop: wrist wrench: wrist force ")
    assert out["aborted"]["reason"].endswith("N is over the 5.0 N limit")
    assert_left_safe(world, out)


@pytest.mark.parametrize(
    "limits, phase, reason",
    [
        (SafetyLimits(max_tip_speed_rad_s=1.0), "feed", "tip motor (active): tip speed -1.57"),
        (SafetyLimits(max_grip_force_n=5.0), "grasp", "gripper: grip force limit 20.0 N"),
        (SafetyLimits(max_speed_m_s=1e-4), "adjust", "arm: twist of 0.064 m/s is over"),
        (
            SafetyLimits(workspace_max=(1.0, 1.0, 0.01)),
            "approach",
            "arm: pose [0.45, 0.0, 0.026] m is outside",
        ),
    ],
)
def test_a_command_over_a_limit_is_refused_before_it_reaches_the_device(model, limits, phase, reason):
    world, _, ep = supervised(model, limits)
    out = run(world, ep)
    assert out["aborted"]["phase"] == phase, out["aborted"]
    assert reason in out["aborted"]["reason"], out["aborted"]
    assert_left_safe(world, out)


def test_ctrl_c_leaves_the_cell_safe_and_keeps_the_episode_so_far(model):
    world, rig, ep = supervised(model)

    def interrupt(*_a):
        raise KeyboardInterrupt

    rig.motors["active"].read = after(world, 1.0, rig.motors["active"].read, interrupt)
    with pytest.raises(OperatorStop) as stop:
        run(world, ep)
    out = stop.value.result
    assert out["aborted"]["reason"] == "operator stop (Ctrl-C)" and out["aborted"]["phase"] == "feed"
    assert any(e["what"] == "counted" for e in out["events"])  # the part that ran is kept
    assert_left_safe(world, out)
    assert isinstance(stop.value, KeyboardInterrupt)  # a bench of many episodes stops too


def test_safe_stop_tries_every_device_and_reports_what_failed(model):
    world, rig, _ = supervised(model)
    world.twist[:] = 0.01
    world.omega["active"] = 1.0
    rig.arm.send_twist = lost("arm")
    problems = safe_stop(rig)
    assert problems == ["arm: arm did not answer"]
    assert world.omega["active"] == 0.0  # the tips held although the arm failed


@pytest.mark.parametrize(
    "kw",
    [
        {"max_speed_m_s": 0.0},
        {"stream_timeout_s": float("nan")},
        {"workspace_min": (0.0, 0.0, 1.0), "workspace_max": (1.0, 1.0, 0.5)},
    ],
)
def test_implausible_limits_are_named(kw):
    with pytest.raises(InvalidInputError, match="SafetyLimits"):
        SafetyLimits(**kw)


def test_refused_commands_are_safety_stops_that_name_the_limit(model):
    _, rig, _ = supervised(model)
    arm = supervise(rig, SafetyLimits(max_speed_m_s=0.1)).arm
    with pytest.raises(RefusedCommandError, match="over the 0.1 m/s limit"):
        arm.send_twist(np.array([0.2, 0, 0, 0, 0, 0]))
    with pytest.raises(RefusedCommandError, match="finite 4x4"):
        arm.send_pose(np.full((4, 4), np.nan))


def test_an_arm_that_has_protective_stopped_counts_as_stopped(model):
    from rotipbot.hardware.interfaces import ProtectiveStopError

    world, rig, _ = supervised(model)

    def refuse(*_a):
        raise ProtectiveStopError("the arm stopped (protective stop)")

    rig.arm.send_twist = refuse
    assert safe_stop(rig) == []
    assert safe_stop(supervise(rig)) == []  # through the guard too
