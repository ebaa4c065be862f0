"""A RoTipBot episode in the simulated cell: the cell's calibrated constants, the
strategy of ``rotipbot.control.episode``, and the ground truth that scores it."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np

from rotipbot.control.episode import Abort, Episode, Strategy, episode_summary
from rotipbot.geometry import se3
from rotipbot.sim.cell import CAMERA_OFFSET, HALF_SPACING, CellConfig, TipSpec
from rotipbot.sim.devices import SimRGBDCamera
from rotipbot.sim.scenarios import SimRig, camera_view_pose, press_pose

VIEW_DISTANCES = (0.2, 0.17, 0.23, 0.15)  # m above the marker's expected place, tried in turn
ACTIVE_OFFSET = 0.015  # m from the corner to the active tip along the bisector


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


def run_sim_episode(cfg: EpisodeConfig, on_event: Callable[[dict[str, Any]], None] | None = None, keep: bool = False) -> dict[str, Any]:
    """Run one episode; returns the outcome (and, with ``keep``, the rig and log for videos)."""
    cell_cfg = CellConfig(material=cfg.material, n_sheets=cfg.n_sheets, stand_tilt_deg=cfg.stand_tilt_deg, tip=TipSpec(variant=cfg.tip), seed=cfg.seed)
    rig = SimRig.create(cell_cfg)
    camera = SimRGBDCamera(rig.cell, seed=cfg.seed)
    camera.connect()
    cell = rig.cell
    wall0 = time.perf_counter()
    ep = Episode(rig, camera, cell.sensor_model, cfg.strategy, cfg.target, on_event, seed=cfg.seed)
    # the cell's calibrated constants: where the marker is printed relative to the stack's
    # corner and where the fingers should meet the stack relative to it
    marker_S = cell.to_stand(cell.data.geom("marker").xpos[None])[0]
    T_S_M = se3.make(p=marker_S)
    T_S_T = cell.T_S_W @ press_pose(cell, ACTIVE_OFFSET, 0.0, clearance=0.0)
    T_M_T = se3.inverse(T_S_M) @ T_S_T
    if cfg.occlude_marker:
        cell.model.geom_rgba[cell.model.geom("marker").id] = (0.9, 0.9, 0.9, 1.0)
    if cfg.stall_tip:
        cell.model.actuator_forcerange[cell.roll_actuator["active"]] = (-1e-6, 1e-6)
    result: dict[str, Any] = {"config": cfg.to_dict(), "target": cfg.target, "aborted": None}
    t0 = cell.time
    try:
        T_W_T = ep.vision([camera_view_pose(cell, marker_S, d) for d in VIEW_DISTANCES], se3.make(p=CAMERA_OFFSET), T_M_T)
        t_approach = cell.time
        if cfg.strategy.tactile_adjustment:
            T_contact = ep.tactile_adjustment(T_W_T)
        else:
            ep._move("approach", T_W_T @ se3.make(p=[0.0, 0.0, -cfg.strategy.pre_contact_offset]))
            T_contact = T_W_T
        result["two_finger_contact"] = len(ep._touching(ep._contacts())) == 2
        T_press = ep.tilt_and_press(T_contact)
        result["approach_s"] = cell.time - t_approach
        result["counted"] = ep.feed(T_press, 2 * HALF_SPACING, cell.material.thickness)
        ep.grasp_and_lift()
    except Abort as exc:
        result["aborted"] = {"phase": exc.phase, "reason": exc.reason}
    finally:
        camera.disconnect()
    result.update(
        grasped=cell.sheets_between_fingers(), robot_time_s=cell.time - t0, wall_s=time.perf_counter() - wall0,
        count_at_s=ep.log.count_at, events=ep.log.events,
    )
    result = episode_summary(result)
    if keep:
        result["_rig"], result["_log"] = rig, ep.log
    else:
        rig.close()
    return result
