"""A RoTipBot episode in the simulated cell: the cell's calibrated constants, the
strategy of ``rotipbot.control.episode``, and the ground truth that scores it."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rotipbot.control.adjustment import align_reference_to_contact
from rotipbot.control.episode import Abort, Episode, Strategy, episode_summary
from rotipbot.geometry import se3
from rotipbot.sim.cell import CAMERA_OFFSET, HALF_SPACING, CellConfig, TipSpec
from rotipbot.sim.devices import SimRGBDCamera
from rotipbot.sim.scenarios import SimRig, camera_view_pose, press_pose

VIEW_DISTANCES = (0.2, 0.17, 0.23, 0.15)  # m above the marker's expected place, tried in turn
ACTIVE_OFFSET = 0.015  # m from the corner to the active tip along the bisector
FORCE_CONTACT_N = 3.0  # N of wrist force change that counts as contact (above noise and inertia)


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
    drop_tactile: float = 0.0  # fault injection: share of tactile frames lost (1.0: the stream dies)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _setup(cfg: EpisodeConfig, on_event: Callable[[dict[str, Any]], None] | None = None, full_res: bool = False) -> tuple[SimRig, SimRGBDCamera, Episode, list[NDArray[np.float64]], NDArray[np.float64]]:
    cell_cfg = CellConfig(material=cfg.material, n_sheets=cfg.n_sheets, stand_tilt_deg=cfg.stand_tilt_deg, tip=TipSpec(variant=cfg.tip), seed=cfg.seed)
    # the edge detector sees full-resolution renders: a 0.1 mm step is a pixel or two wide,
    # and the default 4-px indentation grid would smear it
    rig = SimRig.create(cell_cfg, active_tactile_stride=1 if full_res or cfg.strategy.edge_detection == "learned" else 4)
    camera = SimRGBDCamera(rig.cell, seed=cfg.seed)
    camera.connect()
    cell = rig.cell
    ep = Episode(rig, camera, cell.sensor_model, cfg.strategy, cfg.target, on_event, seed=cfg.seed)
    # the cell's calibrated constants: where the marker is printed relative to the stack's
    # corner, and where the fingers should meet the stack relative to it
    marker_S = cell.to_stand(cell.data.site("marker").xpos[None])[0]
    T_M_T = se3.inverse(se3.make(p=marker_S)) @ cell.T_S_W @ press_pose(cell, ACTIVE_OFFSET, 0.0, clearance=0.0)
    if cfg.occlude_marker:  # something lies on the marker
        cell.model.geom_matid[cell.marker_geoms] = -1
        cell.model.geom_rgba[cell.marker_geoms] = (0.9, 0.9, 0.9, 1.0)
    if cfg.stall_tip:
        cell.model.actuator_forcerange[cell.roll_actuator["active"]] = (-1e-6, 1e-6)
    return rig, camera, ep, [camera_view_pose(cell, marker_S, d) for d in VIEW_DISTANCES], T_M_T


class _DroppingTactile:
    """A tactile sensor whose frames get lost (a USB hiccup): ``read()`` returns None."""

    def __init__(self, sensor: Any, share: float, seed: int) -> None:
        self.sensor, self.share = sensor, share
        self.rng = np.random.default_rng(seed)

    def read(self) -> Any:
        return None if self.rng.random() < self.share else self.sensor.read()


class _RecordingTactile:
    """A tactile sensor whose every reading is also handed to ``sink`` (dataset recording)."""

    def __init__(self, sensor: Any, sink: Callable[[Any], None]) -> None:
        self.sensor, self.sink = sensor, sink

    def read(self) -> Any:
        r = self.sensor.read()
        if r is not None:
            self.sink(r)
        return r


class _LoggedCamera:
    """The wrist camera, each frame also written to the episode log."""

    def __init__(self, camera: SimRGBDCamera, log: Any) -> None:
        self.camera, self.log = camera, log

    def read(self) -> Any:
        f = self.camera.read()
        t = self.camera.cell.time
        self.log.png("/camera/rgb", t, f.rgb)
        self.log.depth_image("/camera/depth", t, f.depth / 1e3)  # millimetres in the 16-bit image
        return f


def run_sim_episode(
    cfg: EpisodeConfig, on_event: Callable[[dict[str, Any]], None] | None = None, keep: bool = False,
    on_step: Callable[[Any], None] | None = None, log_path: Path | None = None,
    on_active_tactile: Callable[[Any], None] | None = None,
) -> dict[str, Any]:
    """Run one episode; returns the outcome (and, with ``keep``, the rig and log for videos).
    ``on_step(cell)`` runs before every physics step (e.g. a video recorder); ``log_path``
    writes every sensor stream, command and event to an MCAP file (Foxglove);
    ``on_active_tactile(reading)`` sees each full-resolution reading of the active tip."""
    mcap = None
    if log_path is not None:
        from rotipbot.sim.mcap_log import McapLog, episode_logger

        mcap = McapLog(log_path)
        user_event = on_event

        def on_event(e: dict[str, Any]) -> None:
            mcap.event(e["t"], e)
            if user_event is not None:
                user_event(e)

    rig, camera, ep, views, T_M_T = _setup(cfg, on_event, full_res=on_active_tactile is not None)
    cell = rig.cell
    if on_active_tactile is not None:
        rig.tactile["active"] = _RecordingTactile(rig.tactile["active"], on_active_tactile)
    if mcap is not None:
        cell.add_hook(episode_logger(mcap, rig))
        ep.camera = _LoggedCamera(camera, mcap)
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
        if cfg.drop_tactile:
            rig.tactile = {n: _DroppingTactile(t, cfg.drop_tactile, cfg.seed + k) for k, (n, t) in enumerate(rig.tactile.items())}
        result["counted"] = ep.feed(T_press, 2 * HALF_SPACING, cell.material.thickness)
        ep.grasp()
        result["grasped_at_closure"] = cell.sheets_between_fingers()
        ep.lift()
        result["lifted"] = True
    except Abort as exc:
        result["aborted"] = {"phase": exc.phase, "reason": exc.reason}
    finally:
        camera.disconnect()
        if mcap is not None:
            mcap.close()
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


def _force_contact(rig: SimRig, ep: Episode) -> NDArray[np.float64] | None:
    """Creep along the approach axis at 1 cm/s until the wrist force changes by
    FORCE_CONTACT_N (3 readings in a row); returns that change (end-effector frame)."""
    bias = np.mean([rig.wrench.read()[:3] for _ in range(10)], axis=0)
    above, f = 0, None
    for _ in range(400):
        f = rig.wrench.read()[:3] - bias
        above = above + 1 if np.linalg.norm(f) > FORCE_CONTACT_N else 0
        if above >= 3:
            break
        rig.arm.send_twist(np.concatenate([rig.arm.pose()[:3, 2] * 0.01, np.zeros(3)]))
        ep._sleep("approach", 0.01)
    rig.arm.send_twist(np.zeros(6))
    ep._sleep("approach", 0.05)
    return f if above >= 3 else None


def run_contact_trial(method: str, seed: int, vision_noise_deg: float = 5.0, n_sheets: int = 5) -> dict[str, Any]:
    """Table II: after the vision estimate (with noise), does one finger / do both touch?

    vision: go to the estimated surface pose; vision+force (WA, without adjustment): creep
    along the approach axis until the wrist senses contact; vision+force: then align to the
    plane the wrist force implies and approach again; vision+force+tactile: Algorithm 1.
    """
    cfg = EpisodeConfig(n_sheets=n_sheets, target=n_sheets, strategy=Strategy(vision_noise_deg=vision_noise_deg, vision_noise_mm=1.0), seed=seed)
    rig, camera, ep, views, T_M_T = _setup(cfg)
    out: dict[str, Any] = {"method": method, "seed": seed, "aborted": None}
    try:
        T_W_T = ep.vision(views, se3.make(p=CAMERA_OFFSET), T_M_T)
        if method == "vision":
            ep._move("approach", T_W_T)
        elif method in ("vision+force (WA)", "vision+force"):
            T_pre = T_W_T @ se3.make(p=[0.0, 0.0, -cfg.strategy.pre_contact_offset])
            ep._move("approach", T_pre)
            f_E = _force_contact(rig, ep)
            if method == "vision+force" and f_E is not None:  # align to the plane the wrist force implies, approach again
                n_W = rig.arm.pose()[:3, :3] @ (f_E / np.linalg.norm(f_E))  # the surface pushes the tool along its normal
                T_ref = align_reference_to_contact(rig.arm.pose(), n_W)
                ep._move("approach", T_ref @ se3.make(p=[0.0, 0.0, -cfg.strategy.pre_contact_offset]))
                _force_contact(rig, ep)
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


def _angle_deg(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0))))


def plane_by_modality_trial(stand_tilt_deg: float, seed: int) -> dict[str, float]:
    """Sec. V-B-1 / Fig. 9: the stack's plane normal from vision (ArUco + depth), from the
    wrist force at first contact, and from the touching tip's tactile frame; errors in deg
    against the simulator's stand normal."""
    from rotipbot.perception.contact_plane import estimate_contact_plane
    from rotipbot.vision.aruco import detect_marker

    cfg = EpisodeConfig(n_sheets=5, target=5, stand_tilt_deg=stand_tilt_deg, seed=seed)
    rig, camera, ep, views, T_M_T = _setup(cfg)
    truth = rig.cell.layout.T_W_S[:3, 2]
    out: dict[str, float] = {"stand_tilt_deg": stand_tilt_deg, "seed": seed}
    try:
        ep._move("vision", views[0])
        frame = camera.read()
        mp = detect_marker(frame.rgb, frame.K, 0.0225, depth=frame.depth, rng=ep.rng)
        T_W_M = rig.arm.pose() @ se3.make(p=CAMERA_OFFSET) @ mp.T_C_M
        out["vision"] = _angle_deg(T_W_M[:3, 2], truth)
        T_W_T = T_W_M @ T_M_T
        ep._move("approach", T_W_T @ se3.make(p=[0.0, 0.0, -cfg.strategy.pre_contact_offset]))
        f_E = _force_contact(rig, ep)
        if f_E is not None:
            out["force"] = _angle_deg(rig.arm.pose()[:3, :3] @ f_E, truth)  # the surface pushes the tool along its normal
        readings = ep._contacts()
        touching = ep._touching(readings)
        if touching:
            r = readings[touching[0]]
            plane = estimate_contact_plane(ep.contact_mask(r), rig.cell.sensor_model, rng=ep.rng)
            T_W_C = rig.arm.pose() @ r.T_E_C
            out["tactile"] = _angle_deg(T_W_C[:3, :3] @ plane.normal, truth)
    except Exception as exc:  # a failed modality is recorded, the sweep goes on
        out["error"] = f"{type(exc).__name__}: {exc}"
    finally:
        camera.disconnect()
        rig.close()
    return out
