"""A RoTipBot episode in the simulated cell: the cell's calibrated constants, the
strategy of ``rotipbot.control.episode``, and the ground truth that scores it."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rotipbot.control.episode import Abort, Episode, Strategy, episode_summary
from rotipbot.geometry import se3
from rotipbot.sim.cell import CAMERA_OFFSET, HALF_SPACING, CellConfig, TipSpec
from rotipbot.sim.devices import SimRGBDCamera
from rotipbot.sim.scenarios import SimRig, camera_view_pose, press_pose

VIEW_DISTANCES = (0.2, 0.17, 0.23, 0.15)  # m above the marker's expected place, tried in turn
ACTIVE_OFFSET = 0.015  # m from the corner to the active tip along the bisector
FORCE_CONTACT_N = 2.0  # wrist force change that counts as contact (above the sensor noise)


@dataclass(frozen=True)
class EpisodeConfig:
    material: str = "printer"
    n_sheets: int = 10
    target: int = 10
    stand_tilt_deg: float = 0.0
    tip: str = "rotip"
    strategy: Strategy = field(default_factory=Strategy)
    seed: int = 0
    occlude_marker: bool = False  # fault injection
    stall_tip: bool = False  # fault injection: the active tip's motor stops turning

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _setup(cfg: EpisodeConfig, on_event: Callable[[dict[str, Any]], None] | None = None) -> tuple[SimRig, SimRGBDCamera, Episode, list[NDArray[np.float64]], NDArray[np.float64]]:
    cell_cfg = CellConfig(material=cfg.material, n_sheets=cfg.n_sheets, stand_tilt_deg=cfg.stand_tilt_deg, tip=TipSpec(variant=cfg.tip), seed=cfg.seed)
    rig = SimRig.create(cell_cfg)
    camera = SimRGBDCamera(rig.cell, seed=cfg.seed)
    camera.connect()
    cell = rig.cell
    ep = Episode(rig, camera, cell.sensor_model, cfg.strategy, cfg.target, on_event, seed=cfg.seed)
    # the cell's calibrated constants: where the marker is printed relative to the stack's
    # corner, and where the fingers should meet the stack relative to it
    marker_S = cell.to_stand(cell.data.geom("marker").xpos[None])[0]
    T_M_T = se3.inverse(se3.make(p=marker_S)) @ cell.T_S_W @ press_pose(cell, ACTIVE_OFFSET, 0.0, clearance=0.0)
    if cfg.occlude_marker:  # something lies on the marker
        g = cell.model.geom("marker").id
        cell.model.geom_matid[g] = -1
        cell.model.geom_rgba[g] = (0.9, 0.9, 0.9, 1.0)
    if cfg.stall_tip:
        cell.model.actuator_forcerange[cell.roll_actuator["active"]] = (-1e-6, 1e-6)
    return rig, camera, ep, [camera_view_pose(cell, marker_S, d) for d in VIEW_DISTANCES], T_M_T


def run_sim_episode(cfg: EpisodeConfig, on_event: Callable[[dict[str, Any]], None] | None = None, keep: bool = False, on_step: Callable[[Any], None] | None = None) -> dict[str, Any]:
    """Run one episode; returns the outcome (and, with ``keep``, the rig and log for videos).
    ``on_step(cell)`` runs before every physics step (e.g. a video recorder)."""
    rig, camera, ep, views, T_M_T = _setup(cfg, on_event)
    cell = rig.cell
    if on_step is not None:
        cell.add_hook(on_step)
    fed_at: list[float] = []  # ground truth: when each sheet's edge passed the active tip

    def watch(c) -> None:
        if len(c.fed) > len(fed_at):
            fed_at.extend([c.time] * (len(c.fed) - len(fed_at)))

    cell.add_hook(watch)
    wall0 = time.perf_counter()
    result: dict[str, Any] = {"config": cfg.to_dict(), "target": cfg.target, "aborted": None, "counted": 0, "lifted": False}
    t0 = cell.time
    try:
        T_W_T = ep.vision(views, se3.make(p=CAMERA_OFFSET), T_M_T)
        t_approach = cell.time
        if cfg.strategy.tactile_adjustment:
            T_contact = ep.tactile_adjustment(T_W_T)
        else:  # straight from the vision estimate to the surface
            ep._move("approach", T_W_T)
            T_contact = T_W_T
        result["two_finger_contact"] = len(ep._touching(ep._contacts())) == 2
        T_press = ep.tilt_and_press(T_contact)
        result["approach_s"] = cell.time - t_approach
        result["counted"] = ep.feed(T_press, 2 * HALF_SPACING, cell.material.thickness)
        ep.grasp()
        result["grasped_at_closure"] = cell.sheets_between_fingers()
        ep.lift()
        result["lifted"] = True
    except Abort as exc:
        result["aborted"] = {"phase": exc.phase, "reason": exc.reason}
    finally:
        camera.disconnect()
    # grasped: the sheets pinched between the fingers when the gripper closed (ground truth);
    # lifting is reported apart (`lifted`): the strip model's lift is not validated
    result.update(grasped=result.get("grasped_at_closure", 0), robot_time_s=cell.time - t0, wall_s=time.perf_counter() - wall0, count_at_s=ep.log.count_at, events=ep.log.events,
                  fed_at_s=[t - ep.feed_started for t in fed_at] if ep.feed_started is not None else [])
    result = episode_summary(result)
    if keep:
        result["_rig"], result["_log"] = rig, ep.log
    else:
        rig.close()
    return result


def run_contact_trial(method: str, seed: int, vision_noise_deg: float = 5.0, n_sheets: int = 5) -> dict[str, Any]:
    """Table II: after the vision estimate (with noise), does one finger / do both touch?

    vision: go to the estimated surface pose; vision+force: creep along the approach axis
    until the wrist senses contact; vision+force+tactile: Algorithm 1.
    """
    cfg = EpisodeConfig(n_sheets=n_sheets, target=n_sheets, strategy=Strategy(vision_noise_deg=vision_noise_deg, vision_noise_mm=1.0), seed=seed)
    rig, camera, ep, views, T_M_T = _setup(cfg)
    out: dict[str, Any] = {"method": method, "seed": seed, "aborted": None}
    try:
        T_W_T = ep.vision(views, se3.make(p=CAMERA_OFFSET), T_M_T)
        if method == "vision":
            ep._move("approach", T_W_T)
        elif method == "vision+force":
            ep._move("approach", T_W_T @ se3.make(p=[0.0, 0.0, -cfg.strategy.pre_contact_offset]))
            bias = rig.wrench.read()[:3]
            for _ in range(400):
                if np.linalg.norm(rig.wrench.read()[:3] - bias) > FORCE_CONTACT_N:
                    break
                rig.arm.send_pose(rig.arm.pose() @ se3.make(p=[0.0, 0.0, 1e-4]))
                ep._sleep("approach", 0.01)
        elif method == "vision+force+tactile":
            ep.tactile_adjustment(T_W_T)
        else:
            raise ValueError(f"unknown contact method {method!r}")
        touching = ep._touching(ep._contacts())
        out.update(one_finger=len(touching) >= 1, two_finger=len(touching) == 2)
    except Abort as exc:
        out.update(one_finger=False, two_finger=False, aborted={"phase": exc.phase, "reason": exc.reason})
    finally:
        camera.disconnect()
        rig.close()
    return out
