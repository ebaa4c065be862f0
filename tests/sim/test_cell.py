import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rotipbot.exceptions import InvalidInputError, InvalidPoseError
from rotipbot.geometry import se3
from rotipbot.hardware import DeviceFaultError, DeviceNotConnectedError, ProtectiveStopError
from rotipbot.sim.cell import CellConfig, TipSpec
from rotipbot.sim.scenarios import PressRoll, press, roll


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"material": "cardboard"}, "unknown material"),
        ({"n_sheets": 16}, "what the stand holds"),
        ({"location": "middle"}, "unknown location"),
        ({"stand_tilt_deg": 90}, "stand_tilt_deg"),
        ({"stand_tilt_deg": float("nan")}, "stand_tilt_deg"),
        ({"timestep": -0.001}, "timestep"),
        ({"timestep": float("nan")}, "timestep"),
        ({"segment": 0.0}, "segment"),
        ({"stand_friction": -1.0}, "stand_friction"),
    ],
)
def test_impossible_requests(kw, message):
    with pytest.raises(InvalidInputError, match=message):
        CellConfig(**kw)
    with pytest.raises(InvalidInputError, match="unknown tip variant"):
        TipSpec(variant="steel")
    for bad in ({"stiffness": -2000.0}, {"damping": float("nan")}, {"roll_speed": 0.0}):
        with pytest.raises(InvalidInputError, match=f"TipSpec.{next(iter(bad))}"):
            TipSpec(**bad)


def test_unreachable_pose_and_unconnected_device(make_rig):
    rig = make_rig(n_sheets=1)
    with pytest.raises(InvalidPoseError, match="reach"):
        rig.arm.send_pose(se3.make(p=[1.5, 0.0, 0.2]))
    rig.gripper.disconnect()
    with pytest.raises(DeviceNotConnectedError):
        rig.gripper.send(0.05)


def test_an_unstable_step_ends_the_task_by_name_instead_of_restarting_the_world(make_rig):
    """MuJoCo's default answer to a blown-up acceleration is to reset the world to t = 0,
    under a strategy that would go on with a clock that ran backwards."""
    rig = make_rig(n_sheets=2)
    rig.cell.step(5)
    t = rig.cell.time
    rig.cell.data.qfrc_applied[:] = 1e30
    with pytest.raises(DeviceFaultError, match="unstable"):
        rig.clock.sleep(0.01)
    assert rig.cell.time > t


def test_sheets_rest_on_tilted_stand(make_rig):
    rig = make_rig(n_sheets=3, stand_tilt_deg=30.0)
    before = [rig.cell.sheet_polyline(i) for i in range(3)]
    rig.clock.sleep(0.5)
    for i in range(3):
        d = np.abs(rig.cell.sheet_polyline(i) - before[i])
        assert d[:, 0].max() < 1e-5  # no sliding along the strip
        assert d[:, 2].max() < 5e-4  # known artefact: the light segments hover by up to ~0.3 mm


def test_press_reaches_normal_force_on_both_tips(pressed_rig):
    cell = pressed_rig.cell
    fz = [(cell.T_S_W[:3, :3] @ cell.tip_contact_force(n))[2] for n in ("active", "passive")]
    assert all(4.0 <= f < 5.0 for f in fz)


def test_wrist_reading_is_contacts_plus_gravity_bias(pressed_rig):
    rig = pressed_rig
    cell = rig.cell
    R_W_E = cell.ee_pose()[:3, :3]
    contacts_E = R_W_E.T @ sum(cell.tip_contact_force(n) for n in ("active", "passive"))
    g_E = R_W_E.T @ cell.model.opt.gravity
    bias = -rig.wrench.config.payload_error * rig.wrench.tool_mass * g_E  # compensation with a wrong mass
    readings = np.array([rig.wrench.read()[:3] for _ in range(200)])
    np.testing.assert_allclose(readings.mean(axis=0), contacts_E + bias, atol=0.2)
    assert readings.std(axis=0).mean() == pytest.approx(rig.wrench.config.force_noise, rel=0.25)


def test_rolling_moves_top_sheet_towards_passive_tip_only(make_rig):
    rig = make_rig(n_sheets=3, material="printer")
    press(rig, PressRoll())
    edges0 = [rig.cell.edge_x(i) for i in range(3)]
    roll(rig, PressRoll(roll_time=2.0), until=lambda r: len(r.cell.fed) == 1)
    moved = [rig.cell.edge_x(i) - e for i, e in zip(range(3), edges0)]
    assert moved[2] > 0.012  # the corner was pulled under the active tip, towards the passive one
    assert rig.cell.fed == [2]  # and past it: the top sheet counts as fed
    assert abs(moved[0]) < 1e-4  # the bottom sheet stays
    assert moved[2] > 2 * abs(moved[1])  # the sheet under the top one lags far behind it
    assert math.degrees(abs(rig.motors["active"].read().angle)) > 60  # the tip turned at ~90 deg/s


def test_stack_fed_one_sheet_at_a_time(make_rig):
    rig = make_rig(n_sheets=4)
    press(rig, PressRoll())
    roll(rig, PressRoll(roll_time=4.0), until=lambda r: len(r.cell.fed) >= 3)
    assert rig.cell.fed == [3, 2, 1]  # top first, in order, each past the active tip
    assert rig.cell.lowest_active == 0  # the block handed over every sheet it held
    assert all(rig.cell.edge_x(i) > rig.cell.tip_centre("active")[0] for i in (1, 2, 3))


def test_gripper_force_limit_respected(make_rig):
    rig = make_rig(n_sheets=1)
    rig.gripper.send(0.0, force_limit=25.0)
    peak = 0.0
    for _ in range(60):
        rig.clock.sleep(0.01)
        peak = max(peak, rig.gripper.read().force)
    assert 20.0 < peak <= 25.0 + 1e-6
    with pytest.raises(InvalidInputError, match="2F-85"):
        rig.gripper.send(0.0, force_limit=500.0)


def test_arm_respects_speed_limit_and_stops_on_force(make_rig):
    rig = make_rig(n_sheets=1)
    T0 = rig.arm.pose()
    rig.arm.send_pose(se3.make(T0[:3, :3], T0[:3, 3] + [0.0, 0.1, 0.0]))
    speeds = []
    for _ in range(50):
        rig.clock.sleep(0.01)
        speeds.append(np.linalg.norm(rig.arm.read().twist[:3]))
    assert max(speeds) <= rig.arm.config.max_speed + 1e-9
    # drive straight down into the stand: the protective stop must end the motion
    rig.arm.send_twist(np.array([0.0, 0.0, -0.05, 0.0, 0.0, 0.0]))
    with pytest.raises(ProtectiveStopError):
        for _ in range(400):
            rig.clock.sleep(0.01)
            rig.arm.send_twist(np.array([0.0, 0.0, -0.05, 0.0, 0.0, 0.0]))


def test_protective_stop_ignores_a_contact_impulse_but_not_a_sustained_force(make_rig):
    """The stop watches the low-passed TCP force, as a UR5e's joint-current estimate does:
    400 N for one 1 ms step (a contact solver impulse) passes, 400 N held for 30 ms stops."""
    rig = make_rig(n_sheets=1)
    gripper = rig.cell.model.body("gripper").id
    rig.clock.sleep(0.05)
    rig.cell.data.xfrc_applied[gripper, :3] = (0.0, 0.0, 400.0)
    rig.cell.step(1)
    rig.cell.data.xfrc_applied[gripper, :3] = 0.0
    rig.cell.step(1)
    assert (
        np.linalg.norm(rig.cell.data.sensor("ft_force").data) < rig.arm.config.force_limit
    )  # the impulse is over
    rig.cell.step(20)
    assert not rig.arm.read().protective_stop
    rig.cell.data.xfrc_applied[gripper, :3] = (0.0, 0.0, 400.0)
    rig.cell.step(30)
    assert rig.arm.read().protective_stop


def test_arm_turns_along_the_geodesic_to_a_rotated_target(make_rig):
    """The servo turns about the world-frame axis of R_target R^T (the geodesic), within
    the angular speed limit, and ends on the target pose."""
    rig = make_rig(n_sheets=1)
    T0 = rig.arm.pose()
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    R_goal = Rotation.from_rotvec(axis * math.radians(40.0)).as_matrix() @ T0[:3, :3]
    rig.arm.send_pose(se3.make(R_goal, T0[:3, 3] + [0.02, 0.0, 0.03]))
    rates = []
    for _ in range(150):
        rig.clock.sleep(0.01)
        state = rig.arm.read()
        rates.append(np.linalg.norm(state.twist[3:]))
        turned = Rotation.from_matrix(state.pose[:3, :3] @ T0[:3, :3].T).as_rotvec()
        if np.linalg.norm(turned) > 1e-3:
            assert turned / np.linalg.norm(turned) == pytest.approx(axis, abs=1e-6)
    assert max(rates) <= rig.arm.config.max_angular_speed + 1e-9
    assert rig.arm.at_target(1e-6)
    np.testing.assert_allclose(rig.arm.pose()[:3, :3], R_goal, atol=1e-6)
    np.testing.assert_allclose(rig.arm.pose()[:3, 3], T0[:3, 3] + [0.02, 0.0, 0.03], atol=1e-6)


def test_tip_motor_speed_and_tacrot_limit(make_rig):
    rig = make_rig(n_sheets=1, tip=TipSpec(variant="tacrot"))
    m = rig.motors["active"]
    m.send_velocity(math.radians(360))
    rig.clock.sleep(0.5)
    assert math.degrees(m.read().velocity) == pytest.approx(360, rel=0.05)
    rig.clock.sleep(2.0)
    assert math.degrees(m.read().angle) == pytest.approx(720, abs=2.0)  # TacRot's +-720 deg stop


def test_determinism(make_rig):
    runs = []
    for _ in range(2):
        rig = make_rig(n_sheets=2, seed=5)
        press(rig, PressRoll())
        roll(rig, PressRoll(roll_time=0.3))
        runs.append(rig.cell.data.qpos.copy())
    np.testing.assert_array_equal(runs[0], runs[1])
