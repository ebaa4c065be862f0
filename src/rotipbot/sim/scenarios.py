"""Scripted uses of the simulated rig: the press-and-roll every bench and test builds on."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rotipbot.geometry import rotation_about, se3
from rotipbot.hardware.rig import Rig, RigCalibration
from rotipbot.sim.cell import (
    CAMERA_OFFSET,
    HALF_SPACING,
    MARKER_LENGTH,
    CellConfig,
    SimCell,
)
from rotipbot.sim.devices import (
    SimArm,
    SimClock,
    SimGripper,
    SimRGBDCamera,
    SimTactileSensor,
    SimTipMotor,
    SimWrenchSensor,
)

ACTIVE_OFFSET = (
    0.015  # m from the corner to the active tip along the bisector, where the fingers meet the stack
)


@dataclass(kw_only=True)
class SimRig(Rig):
    """A simulated cell's devices, connected, as the strategy receives a real cell's; the
    cell itself (``cell``) is for scoring, scripted scenes and fault injection only."""

    cell: SimCell
    tactile: dict[str, SimTactileSensor]  # type: ignore[assignment]

    @classmethod
    def create(cls, cfg: CellConfig = CellConfig(), tactile_stride: int = 2) -> SimRig:
        """``tactile_stride``: the pixel grid on which the tips' indentation is computed
        before the renderer draws the full-resolution image."""
        cell = SimCell(cfg)
        rig = cls(
            cell=cell,
            clock=SimClock(cell),
            arm=SimArm(cell),
            gripper=SimGripper(cell),
            motors={n: SimTipMotor(cell, n) for n in ("active", "passive")},
            wrench=SimWrenchSensor(cell, seed=cfg.seed),
            tactile={
                n: SimTactileSensor(cell, n, stride=tactile_stride, seed=cfg.seed + k)
                for k, n in enumerate(("active", "passive"))
            },
            camera=SimRGBDCamera(cell, seed=cfg.seed),
            calibration=sim_calibration(cell),
        )
        for d in (rig.arm, rig.gripper, rig.wrench, rig.camera, *rig.motors.values(), *rig.tactile.values()):
            d.connect()
        return rig

    def close(self) -> None:
        self.camera.disconnect()
        self.cell.close()


def sim_calibration(cell: SimCell) -> RigCalibration:
    """The simulated cell's constants, as a lab would measure them on its robot: the wrist
    camera's mount, the fingers' mounts and spacing, the marker and where the fingers should
    meet the stack relative to it (a scene without a printed marker, away from the corner,
    measures from the stack's corner frame instead)."""
    has_marker = "marker" in [cell.model.site(i).name for i in range(cell.model.nsite)]
    marker_S = cell.to_stand(cell.data.site("marker").xpos[None])[0] if has_marker else np.zeros(3)
    T_M_T = (
        se3.inverse(se3.make(p=marker_S)) @ cell.T_S_W @ press_pose(cell, ACTIVE_OFFSET, 0.0, clearance=0.0)
    )
    T_E_W = se3.inverse(cell.ee_pose())
    fingers = {}
    for n in ("active", "passive"):
        b = cell.model.body(f"finger_{n}").id
        fingers[n] = T_E_W @ se3.make(cell.data.xmat[b].reshape(3, 3), cell.data.xpos[b])
    return RigCalibration(
        T_E_camera=se3.make(p=CAMERA_OFFSET),
        finger_spacing=2 * HALF_SPACING,
        T_E_finger=fingers,
        marker_length=MARKER_LENGTH,
        T_M_T=T_M_T,
        tactile_sensor=cell.cfg.sensor,
    )


def stack_top(cell: SimCell) -> float:
    return cell.cfg.n_sheets * cell.material.thickness


def press_pose(cell: SimCell, active_offset: float, tilt_deg: float, clearance: float) -> NDArray[np.float64]:
    """End-effector pose with both tips ``clearance`` above the stack, the active tip
    ``active_offset`` from the strip's start, the gripper tilted by ``tilt_deg`` about its x."""
    r = cell.sensor_model.membrane.radius
    x0 = float(cell.layout.segment_x0[0])
    p_S = np.array([x0 + active_offset + HALF_SPACING, 0.0, stack_top(cell) + r + clearance])
    R_S_E = rotation_about("x", math.pi) @ rotation_about("x", math.radians(tilt_deg))
    return cell.layout.T_W_S @ se3.make(R_S_E, p_S)


def camera_view_pose(
    cell: SimCell, target_S: NDArray[np.float64], distance: float = 0.25
) -> NDArray[np.float64]:
    """End-effector pose that puts the wrist camera ``distance`` above a point of the stand frame."""
    R_W_E = cell.layout.T_W_S[:3, :3] @ rotation_about("x", math.pi)
    p_W = cell.layout.T_W_S[:3, :3] @ (np.asarray(target_S) + [0.0, 0.0, distance]) + cell.layout.T_W_S[:3, 3]
    return se3.make(R_W_E, p_W - R_W_E @ CAMERA_OFFSET)


def feed_velocity(cell: SimCell, speed: float) -> float:
    """Spin of the active tip that moves its lowest point towards the passive tip (+x of S)."""
    axis_S = (cell.T_S_W[:3, :3] @ cell.ee_pose()[:3, :3])[:, 2]
    return -math.copysign(speed, axis_S[1]) if abs(axis_S[1]) > 1e-9 else speed


@dataclass(frozen=True)
class PressRoll:
    active_offset: float = 0.015
    tilt_deg: float = 60.0
    normal_force: float = 4.0  # N per finger (paper Sec. V-C-1)
    roll_time: float = 2.0
    roll_speed: float = math.radians(90.0)
    approach_step: float = 2e-4  # m per 20 ms while seeking contact


def move_to(rig: SimRig, T: NDArray[np.float64], timeout: float = 10.0) -> None:
    rig.arm.send_pose(T)
    t_end = rig.cell.time + timeout
    while not rig.arm.at_target():
        if rig.cell.time > t_end:
            raise TimeoutError(f"arm did not reach its target within {timeout} s")
        rig.clock.sleep(0.01)


def press(rig: SimRig, p: PressRoll = PressRoll()) -> float:
    """Approach from above and stop when both tips push with ``normal_force``; returns the time."""
    cell = rig.cell
    move_to(rig, press_pose(cell, p.active_offset, p.tilt_deg, clearance=0.03))
    T = press_pose(cell, p.active_offset, p.tilt_deg, clearance=0.003)
    move_to(rig, T)
    n_S = cell.T_S_W[:3, :3]
    for _ in range(2000):
        f = [(n_S @ cell.tip_contact_force(n))[2] for n in ("active", "passive")]
        if min(f) >= p.normal_force:
            break
        T = se3.make(p=cell.layout.T_W_S[:3, :3] @ [0, 0, -p.approach_step]) @ T
        rig.arm.send_pose(T)
        rig.clock.sleep(0.02)
    return cell.time


def roll(rig: SimRig, p: PressRoll = PressRoll(), on_step=None, until=None) -> None:
    """Spin the active tip for ``roll_time`` (or until ``until(rig)``) while the passive one holds."""
    rig.motors["passive"].hold()
    rig.motors["active"].send_velocity(feed_velocity(rig.cell, p.roll_speed))
    steps = int(round(p.roll_time / 0.01))
    for _ in range(steps):
        rig.clock.sleep(0.01)
        if on_step is not None:
            on_step(rig)
        if until is not None and until(rig):
            break
    rig.motors["active"].send_velocity(0.0)
    rig.motors["active"].hold()
