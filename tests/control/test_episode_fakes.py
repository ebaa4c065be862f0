"""The strategy on the scripted cell of ``fakes.scripted`` (no MuJoCo): the episode's own
logic (phases, counting, aborts) is what is tested."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fakes.scripted import K_TIP, StubPerception, make_episode, run_from_vision_estimate

from rotipbot.control.episode import CONTACT_AREA_PX, Strategy
from rotipbot.geometry import se3
from rotipbot.perception.counting import feed_counter


def test_the_episode_runs_on_fake_devices_and_stops_at_the_count(model):
    world, ep = make_episode(model, target=3)
    out = run_from_vision_estimate(world, ep)
    assert out["aborted"] is None, out
    assert out["counted"] == 3
    assert out["phases"][:2] == ["adjust:contact", "adjust:pressed"] and out["phases"][-1] == "grasp:closed"
    assert [p for p in out["phases"] if p == "feed:counted"] == ["feed:counted"] * 3
    # pressed from the zeroed wrist (its 0.3 N bias gone) to 2 x 4 N, in 0.2 mm steps of both elastomers
    event = next(e for e in ep.log.events if e["what"] == "pressed")
    pressed = event["wrist_force"]
    assert 8.0 <= pressed < 8.0 + 2 * K_TIP * 2e-4
    # the split from the tactile images: the tips are pressed equally deep, so they share it equally
    assert (
        event["tip_forces"] == pytest.approx([pressed / 2, pressed / 2], rel=0.05)
        and min(event["tip_forces"]) >= 4.0
    )
    assert (
        min(world.penetration("active"), world.penetration("passive")) > 1e-3
    )  # both tips still pressed after CA
    # counted when each scripted edge had rolled past the axis by HELD_PAST_AXIS: (3 mm + 1.5 mm) / surface speed after it appeared
    speed = math.radians(90) * model.membrane.radius
    assert ep.log.count_at[0] == pytest.approx(0.0045 / speed, abs=2 / 30)
    assert np.diff(ep.log.count_at) == pytest.approx([world.feed_every] * 2, abs=2 / 30)
    # every feed frame is logged with what the counter got: replayed, it gives the same counts
    frames = ep.log.feed_frames
    assert np.all(np.diff([f.timestamp for f in frames]) > 0) and frames[-1].count == 3
    assert all(np.linalg.norm(f.feed_dir_C) == pytest.approx(1.0) for f in frames)
    again = feed_counter(ep.counter.step, refind=ep.perception.loses_edges)
    assert [again.update([(x, 0.0) for x in f.edges]) for f in frames] == [f.count for f in frames]


@pytest.mark.parametrize("loses_edges", [False, True])
def test_a_count_from_a_detector_that_loses_edges_is_fed_on_over_the_stop_margin(model, loses_edges):
    """The oracle-like perception stops the tip on the frame that counts the target; one
    that loses edges (whose count can lead its sheet) turns it on for the counter's stop
    margin first."""
    world, ep = make_episode(model, target=2)
    ep.perception.loses_edges = loses_edges
    out = run_from_vision_estimate(world, ep)
    assert out["aborted"] is None and out["counted"] >= 2, out
    stopped = next(e for e in ep.log.events if e["what"] == "stopped")["feed_s"]
    margin = ep.counter.stop_margin
    assert (margin > 0) == loses_edges
    speed = math.radians(90) * model.membrane.radius
    assert stopped - ep.log.count_at[-1] == pytest.approx(margin / speed, abs=1.5 / 30)


def test_pressing_goes_on_until_the_lighter_tip_carries_the_normal_force(model):
    """On a surface sloping 1.5 deg along the tips' line, that vision did not see, one tip
    sinks deeper: the press stops when the shallower one carries 4 N, not at 8 N in all."""
    world, ep = make_episode(model, target=1, slope=0.026)
    T_W_T = se3.make(world.T[:3, :3], [0.45, 0.0, model.membrane.radius + 0.002])
    ep.tilt_and_press(ep.tactile_adjustment(T_W_T))
    true = {n: K_TIP * world.penetration(n) for n in ("active", "passive")}
    est = dict(
        zip(("active", "passive"), next(e for e in ep.log.events if e["what"] == "pressed")["tip_forces"])
    )
    assert min(true.values()) >= 4.0 - 0.5 and max(true.values()) > min(true.values()) + 0.5
    assert est == pytest.approx(true, abs=0.5)


def test_without_tactile_adjustment_the_press_stops_at_twice_the_normal_force_at_the_wrist(model):
    """ "S" has no tactile split: on the same unseen slope it stops at 2 x 4 N at the wrist,
    however the tips share it, so the shallower tip is left below the normal force."""
    world, ep = make_episode(model, target=1, slope=0.026, strategy=Strategy(tactile_adjustment=False))
    T_W_T = se3.make(world.T[:3, :3], [0.45, 0.0, model.membrane.radius + 0.002])
    ep.tilt_and_press(ep.straight_approach(T_W_T))
    event = next(e for e in ep.log.events if e["what"] == "pressed")
    true = sorted(K_TIP * world.penetration(n) for n in ("active", "passive"))
    assert 8.0 <= event["wrist_force"] < 8.0 + 2 * K_TIP * 2e-4
    assert event["tip_forces"] == pytest.approx(
        [event["wrist_force"] / 2] * 2, abs=0.01
    )  # assumed, not measured
    assert true[0] < 4.0 - 0.5 and sum(true) == pytest.approx(event["wrist_force"], abs=0.5)


@pytest.mark.parametrize(
    "fault, reason",
    [
        ("drop", "tactile stream lost"),
        ("freeze", "tactile stream frozen"),
        ("dark", "tactile camera dark"),
        ("stall", "stalled tip"),
        ("noise", "implausible tactile frame"),
    ],
)
def test_a_failing_stream_or_motor_aborts_the_feed_with_its_reason(model, fault, reason):
    world, ep = make_episode(model, target=3, fault=fault)
    out = run_from_vision_estimate(world, ep)
    assert out["aborted"] is not None and out["aborted"][0] == "feed", out
    assert out["aborted"][1].startswith(reason)
    assert "grasp:closed" not in out["phases"]


def test_a_device_fault_ends_the_episode_by_name_and_leaves_the_cell_safe(model):
    """A device that fails mid-feed (here the cell's physics) ends the episode as an abort
    with its reason; the tips are held and nothing is left moving."""
    world, ep = make_episode(model, target=3, fault="unstable")
    T_W_T = se3.make(world.T[:3, :3], [0.45, 0.0, ep.model.membrane.radius + 0.002])
    out = ep.run_from_target(T_W_T, 1e-4)
    assert out["aborted"]["phase"] == "feed", out["aborted"]
    assert out["aborted"]["reason"].startswith("device fault: simulation unstable")
    assert out["aborted"]["unsafe"] == [] and world.omega["active"] == 0.0
    assert not out["lifted"]


def test_without_counting_the_feed_lasts_the_fixed_time(model):
    world, ep = make_episode(model, target=2, strategy=Strategy(counting=False))
    out = run_from_vision_estimate(world, ep)
    assert out["aborted"] is None
    stop = next(e for e in ep.log.events if e["what"] == "stopped")
    speed = math.radians(90) * model.membrane.radius
    assert stop["feed_s"] == pytest.approx(2 * 0.015 / speed, abs=2 / 30)  # t_feed = N l_c / v_feed


def test_a_one_frame_blob_before_contact_is_not_taken_for_a_touch(model):
    """Sensor noise can make a segmenter see a blob on a free tip for one frame: the
    approach goes on until contact shows in two frames, and the tips then touch for real."""
    world, ep = make_episode(model, target=1)

    class Blip(StubPerception):
        blipped = False

        def contact(self, frame):
            mask = super().contact(frame)
            if not self.blipped and world.T[2, 3] < 0.0165 and world.penetration("passive") == 0.0:
                self.blipped = True
                mask = np.zeros_like(mask)
                mask[200:230, 300:330] = True  # 900 px: above CONTACT_AREA_PX
            return mask

    ep.perception = Blip(ep.perception.sensors)
    out = run_from_vision_estimate(world, ep)
    assert ep.perception.blipped
    assert out["aborted"] is None, out
    first = next(e for e in ep.log.events if e["what"] == "contact")
    assert first["iteration"] == 0 and sorted(first["tips"]) == ["active", "passive"]


def test_the_arm_stands_still_while_the_next_frame_confirms_a_touch(model):
    """Waiting for the second frame must not press on: the tips stop where contact first
    showed (at the creep's 10 mm/s a frame more of motion is 0.3 mm deeper into the stack)."""
    world, ep = make_episode(model, target=1)
    seen: list[float] = []
    stopped: list[float] = []

    class Watch(StubPerception):
        def contact(self, frame):
            mask = super().contact(frame)
            if not seen and mask.sum() >= CONTACT_AREA_PX:
                seen.append(world.penetration("passive"))
            return mask

    servo_to = ep.servo_to

    def watched(phase, T_ref):
        tips = servo_to(phase, T_ref)
        stopped.append(world.penetration("passive"))
        return tips

    ep.perception = Watch(ep.perception.sensors)
    ep.servo_to = watched
    out = run_from_vision_estimate(world, ep)
    assert out["aborted"] is None, out
    assert seen[0] > 0 and stopped[0] == pytest.approx(seen[0], abs=2e-5)


def test_a_touch_that_vanishes_for_good_ends_the_adjustment_by_name(model):
    """A segmenter that loses every touch after the first frames leaves nothing to align
    to: the adjustment ends with a reason, not in a crash or an endless approach."""
    world, ep = make_episode(model, target=1)

    class Flaky(StubPerception):
        frames = 0

        def contact(self, frame):
            mask = super().contact(frame)
            if mask.sum() > 0:
                self.frames += 1
            return mask if self.frames <= 2 else np.zeros_like(mask)

    ep.perception = Flaky(ep.perception.sensors)
    out = run_from_vision_estimate(world, ep)
    assert out["aborted"] is not None and out["aborted"][0] == "adjust", out
    # the scripted arm drives on into the stack until the true contact is implausibly large
    assert out["aborted"][1].startswith(("no contact before the phase timeout", "implausible tactile frame"))
    assert "adjust:pressed" not in out["phases"]


def test_a_feed_that_starts_without_contact_under_the_active_tip_aborts_by_name(model):
    """Pressed without the tactile adjustment, the active tip can end up off the stack: the
    feed cannot tell which way to spin and ends the episode, instead of raising."""
    from rotipbot.control.episode import Abort

    world, ep = make_episode(model, target=1)
    T_W_T = se3.make(world.T[:3, :3], [0.45, 0.0, model.membrane.radius + 0.002])
    T_press = ep.tilt_and_press(ep.tactile_adjustment(T_W_T))
    active = ep.rig.tactile["active"]

    class Lifted(StubPerception):
        def contact(self, frame):
            mask = super().contact(frame)
            return np.zeros_like(mask) if frame is active.read() else mask

    ep.perception = Lifted(ep.perception.sensors)
    ep.rig.clock.sleep(0.1)  # new frames, not the press's (their masks are kept)
    with pytest.raises(Abort, match="no contact plane under the active tip: contact mask is empty"):
        ep.feed(T_press, thickness=1e-4)
