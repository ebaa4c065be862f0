"""A RoTipBot episode in the simulated cell: the cell's calibrated constants, the
strategy of ``rotipbot.control.episode``, and the ground truth that scores it."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from rotipbot.control.baselines import contact_trial, force_contact
from rotipbot.control.episode import Episode, Strategy, episode_summary
from rotipbot.exceptions import InvalidInputError
from rotipbot.geometry import se3
from rotipbot.hardware.interfaces import (
    RGBDCamera,
    RGBDFrame,
    TactileFrame,
    TactileSensor,
    Wrapped,
)
from rotipbot.materials import get_material
from rotipbot.perception.edges import check_score
from rotipbot.perception.pipeline import LearnedPerception, TactilePerception
from rotipbot.sim.cell import DEFAULT_TIMESTEP, TIP_VARIANTS, CellConfig, TipSpec, check_stand, check_timestep
from rotipbot.sim.devices import SimTactileSensor, TactileTruth
from rotipbot.sim.oracle import MixedPerception, OraclePerception
from rotipbot.sim.scenarios import SimRig, camera_view_pose

VIEW_DISTANCES = (0.2, 0.17, 0.23, 0.15)  # m above the marker's expected place, tried in turn
PERCEPTIONS = ("oracle", "learned", "learned-contact")
# the perceptions that use each of learned perception's models: "learned-contact" finds
# the sheet ends with the oracle
USED_BY = {"segmenter": ("learned", "learned-contact"), "edges": ("learned",), "edge_conf": ("learned",)}
# The API's default is the labelled oracle, the fast upper bound for studies of the strategy
# alone; the command line runs the shipped models (`rotipbot.cli.common.CLI_PERCEPTION`).
DEFAULT_PERCEPTION = "oracle"
# episodes at 1 ms are keyed without their step, so the episodes stored at results versions up
# to 10 (all at 1 ms) are found again by `--timestep 0.001`
UNKEYED_TIMESTEP = 0.001


def without_unkeyed_step(d: dict[str, Any]) -> dict[str, Any]:
    """A config's stored form without its ``timestep`` where that is 1 ms."""
    return {k: v for k, v in d.items() if not (k == "timestep" and v == UNKEYED_TIMESTEP)}


_LEARNED: dict[tuple[str, float | None], LearnedPerception] = {}  # the ONNX sessions, loaded once per process


@dataclass(frozen=True)
class EpisodeConfig:
    material: str = "printer"
    n_sheets: int = 10
    target: int = 10
    stand_tilt_deg: float = 0.0
    tip: str = "rotip"
    strategy: Strategy = field(default_factory=Strategy)
    # "learned": the shipped models on the rendered images; "oracle": the simulator's ground
    # truth (the upper bound); "learned-contact": learned contact, the oracle's edges
    perception: str = DEFAULT_PERCEPTION
    segmenter: str | None = None  # learned perception's contact segmenter (.onnx); None: the shipped one
    edges: str | None = None  # learned perception's sheet-end finder (.onnx); None: the shipped one
    edge_conf: float | None = None  # the score its YOLO detections must reach; None: the detector's own
    seed: int = 0
    timestep: float = DEFAULT_TIMESTEP  # the physics step (s)
    occlude_marker: bool = False  # fault injection
    stall_tip: bool = False  # fault injection: the active tip's motor stops turning
    drop_tactile: float = (
        0.0  # fault injection once pressed: share of tactile frames lost (1.0: the stream dies)
    )

    def __post_init__(self) -> None:
        get_material(self.material)  # names the known materials when unknown
        if self.perception not in PERCEPTIONS:
            raise InvalidInputError(f"perception must be one of {PERCEPTIONS}, got {self.perception!r}")
        if self.tip not in TIP_VARIANTS:
            raise InvalidInputError(f"tip must be one of {TIP_VARIANTS}, got {self.tip!r}")
        check_stand(self.n_sheets, self.stand_tilt_deg)
        if not 1 <= self.target <= self.n_sheets:
            raise InvalidInputError(f"target must be 1..n_sheets ({self.n_sheets}), got {self.target}")
        for name, what in (("segmenter", "contact-segmentation"), ("edges", "sheet-end")):
            path = getattr(self, name)
            if path is None:
                continue
            if self.perception not in USED_BY[name]:
                raise InvalidInputError(
                    f"{name} (a {what} model) is for learned perception, not {self.perception!r}"
                )
            if not Path(path).is_file():
                raise InvalidInputError(f"{name}: no {what} model at {path}")
        if self.edge_conf is not None:
            if self.perception not in USED_BY["edge_conf"]:
                raise InvalidInputError(f"edge_conf is for learned perception, not {self.perception!r}")
            check_score(self.edge_conf, "edge_conf")
        check_timestep(self.timestep)
        if not 0.0 <= self.drop_tactile <= 1.0:
            raise InvalidInputError(f"drop_tactile is a share of frames in [0, 1], got {self.drop_tactile}")

    def with_models(self, **models: Any) -> EpisodeConfig:
        """This episode with the given learned-perception models (``segmenter``, ``edges``,
        ``edge_conf``; None: left as it is), each only where its perception uses it."""
        given = {k: v for k, v in models.items() if v is not None and self.perception in USED_BY[k]}
        return replace(self, **given) if given else self

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for k in ("segmenter", "edges", "edge_conf"):  # unset: stored episodes keep their keys
            if d[k] is None:
                del d[k]
        return without_unkeyed_step(d)


def make_perception(
    name: str,
    rig: SimRig,
    edges: str | None = None,
    edge_conf: float | None = None,
    segmenter: str | None = None,
) -> TactilePerception:
    if name == "oracle":
        return OraclePerception(rig.tactile)
    key = (segmenter or "shipped", edges or "shipped", edge_conf)
    if key not in _LEARNED:
        _LEARNED[key] = LearnedPerception(segmenter=segmenter, edges=edges, edge_conf=edge_conf)
    if name == "learned-contact":
        return MixedPerception(contact=_LEARNED[key], edges=OraclePerception(rig.tactile))
    return _LEARNED[key]


class _FaultyTactile(Wrapped, TactileSensor):
    """A tactile sensor whose frames get lost (a USB hiccup) once ``enabled``: ``read()``
    returns None for a share of the frames."""

    def __init__(self, sensor: SimTactileSensor, share: float, seed: int) -> None:
        super().__init__(sensor)
        self.share, self.enabled = share, False
        self.rng = np.random.default_rng(seed)

    def read(self) -> TactileFrame | None:
        return None if self.enabled and self.rng.random() < self.share else self.inner.read()


class _LoggedCamera(Wrapped, RGBDCamera):
    """The wrist camera, each frame also written to the episode log."""

    def __init__(self, camera: RGBDCamera, log: Any, clock: Any) -> None:
        super().__init__(camera)
        self.log, self.clock = log, clock

    def read(self) -> RGBDFrame:
        f = self.inner.read()
        t = self.clock.now()
        self.log.png("/camera/rgb", t, f.rgb)
        self.log.depth_image("/camera/depth", t, f.depth / 1e3)  # millimetres in the 16-bit image
        return f


def build_episode(
    cfg: EpisodeConfig, on_event: Callable[[dict[str, Any]], None] | None = None
) -> tuple[SimRig, Episode, list[NDArray[np.float64]]]:
    """The simulated cell, the strategy on it with the configured perception, and the
    viewpoints from which it looks for the marker."""
    cell_cfg = CellConfig(
        material=cfg.material,
        n_sheets=cfg.n_sheets,
        stand_tilt_deg=cfg.stand_tilt_deg,
        tip=TipSpec(variant=cfg.tip),
        seed=cfg.seed,
        timestep=cfg.timestep,
    )
    rig = SimRig.create(cell_cfg)
    cell = rig.cell
    ep = Episode(
        rig,
        make_perception(cfg.perception, rig, cfg.edges, cfg.edge_conf, cfg.segmenter),
        cfg.strategy,
        cfg.target,
        on_event,
        seed=cfg.seed,
        model=cell.sensor_model,
    )
    if cfg.occlude_marker:  # something lies on the marker
        cell.model.geom_matid[cell.marker_geoms] = -1
        cell.model.geom_rgba[cell.marker_geoms] = (0.9, 0.9, 0.9, 1.0)
    if cfg.stall_tip:
        cell.model.actuator_forcerange[cell.roll_actuator["active"]] = (-1e-6, 1e-6)
    marker_S = cell.to_stand(cell.data.site("marker").xpos[None])[0]
    return rig, ep, [camera_view_pose(cell, marker_S, d) for d in VIEW_DISTANCES]


def run_sim_episode(
    cfg: EpisodeConfig,
    on_event: Callable[[dict[str, Any]], None] | None = None,
    keep: bool = False,
    on_step: Callable[[Any], None] | None = None,
    log_path: Path | None = None,
    on_active_tactile: Callable[[TactileFrame, TactileTruth], None] | None = None,
) -> dict[str, Any]:
    """Run one episode; returns the outcome scored against the simulator's ground truth
    (and, with ``keep``, the rig and log for videos). ``on_step(cell)`` runs before every
    physics step (e.g. a video recorder); ``log_path`` writes every sensor stream, command
    and event to an MCAP file (Foxglove); ``on_active_tactile(frame, truth)`` sees each
    new frame of the active tip with its ground truth (dataset recording)."""
    mcap = None
    truth: dict[str, Any] = {}
    holder: dict[str, Any] = {}

    def score(e: dict[str, Any]) -> None:  # ground truth at the moments that decide the outcome
        rig = holder["rig"]
        if e["what"] == "pressed":
            n_W = rig.cell.layout.T_W_S[:3, 2]  # the stack's normal: what the press is measured along
            f = [float(rig.cell.tip_contact_force(n) @ n_W) for n in ("active", "passive")]
            truth["press"] = {
                "wrist_estimate_N": e["wrist_force"],
                "tip_estimates_N": e["tip_forces"],
                "true_tip_forces_N": [round(x, 3) for x in f],
                "error_N": round(e["wrist_force"] - sum(f), 3),
                "tip_errors_N": [round(a - b, 3) for a, b in zip(e["tip_forces"], f)],
            }
            for t in rig.tactile.values():
                if isinstance(t, _FaultyTactile):
                    t.enabled = True
        elif e["what"] == "closed":
            truth["grasped_at_closure"] = rig.cell.sheets_between_fingers()
        if mcap is not None:
            mcap.event(e["t"], e)
        if on_event is not None:
            on_event(e)

    rig, ep, views = build_episode(cfg, score)
    holder["rig"] = rig
    cell = rig.cell
    if log_path is not None:
        from rotipbot.hardware.mcap_log import McapLog, RigLogger

        mcap = McapLog(log_path)
        logger = RigLogger(mcap, rig)
        cell.add_hook(lambda c: logger(c.time))
        rig.camera = _LoggedCamera(rig.camera, mcap, rig.clock)
    if cfg.drop_tactile:
        rig.tactile = {
            n: _FaultyTactile(t, cfg.drop_tactile, cfg.seed + k)
            for k, (n, t) in enumerate(rig.tactile.items())
        }  # type: ignore[misc]
    if on_active_tactile is not None:
        cell_sensor(rig, "active").listeners.append(on_active_tactile)
    if on_step is not None:
        cell.add_hook(on_step)
    fed_at: list[float] = []  # ground truth: when each sheet's edge passed the active tip

    def watch(c: Any) -> None:
        if len(c.fed) > len(fed_at):
            fed_at.extend([c.time] * (len(c.fed) - len(fed_at)))

    cell.add_hook(watch)
    wall0 = time.perf_counter()
    try:
        result: dict[str, Any] = {"config": cfg.to_dict(), **ep.run(views, cell.material.thickness)}
    finally:
        if mcap is not None:
            mcap.close()
    # grasped: the sheets pinched between the fingers when the gripper closed (ground truth);
    # lifting is reported apart (`lifted`): the strip model's lift is not validated
    result.update(
        grasped=truth.get("grasped_at_closure", 0),
        wall_s=time.perf_counter() - wall0,
        press=truth.get("press"),
        fed_at_s=[t - ep.feed_started for t in fed_at] if ep.feed_started is not None else [],
    )
    result = episode_summary(result)
    if keep:
        result["_rig"], result["_log"] = rig, ep.log
    else:
        rig.close()
    return result


def cell_sensor(rig: SimRig, name: str) -> SimTactileSensor:
    """The simulated sensor behind a tip, through any fault-injection wrapper."""
    t = rig.tactile[name]
    return t.inner if isinstance(t, _FaultyTactile) else t


class ContactTrial(NamedTuple):
    """A Table II trial as a bench's job: the arguments of ``run_contact_trial``."""

    method: str
    seed: int
    vision_noise_deg: float = 5.0
    n_sheets: int = 5
    perception: str = DEFAULT_PERCEPTION
    timestep: float = DEFAULT_TIMESTEP

    def key_fields(self) -> list[Any]:
        """What keys its stored result: at 1 ms without the step, as ``EpisodeConfig.to_dict``."""
        return list(without_unkeyed_step(self._asdict()).values())


def run_contact_trial(
    method: str,
    seed: int,
    vision_noise_deg: float = 5.0,
    n_sheets: int = 5,
    perception: str = DEFAULT_PERCEPTION,
    timestep: float = DEFAULT_TIMESTEP,
) -> dict[str, Any]:
    """Table II in the simulated cell (the methods: ``rotipbot.control.baselines``)."""
    cfg = EpisodeConfig(
        n_sheets=n_sheets,
        target=n_sheets,
        strategy=Strategy(vision_noise_deg=vision_noise_deg, vision_noise_mm=1.0),
        perception=perception,
        seed=seed,
        timestep=timestep,
    )
    rig, ep, views = build_episode(cfg)
    try:
        return {**contact_trial(ep, method, views), "seed": seed}
    finally:
        rig.close()


def _angle_deg(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0))))


def plane_by_modality_trial(
    stand_tilt_deg: float, seed: int, perception: str = DEFAULT_PERCEPTION
) -> dict[str, float]:
    """Sec. V-B-1 / Fig. 9: the stack's plane normal from vision (ArUco + depth), from the
    wrist force at first contact, and from the touching tip's tactile frame; errors in deg
    against the simulator's stand normal."""
    from rotipbot.perception.contact_plane import estimate_contact_plane
    from rotipbot.vision.aruco import detect_marker

    cfg = EpisodeConfig(n_sheets=5, target=5, stand_tilt_deg=stand_tilt_deg, seed=seed, perception=perception)
    rig, ep, views = build_episode(cfg)
    truth = rig.cell.layout.T_W_S[:3, 2]
    cal = rig.calibration
    out: dict[str, float] = {"stand_tilt_deg": stand_tilt_deg, "seed": seed}
    try:
        ep.move("vision", views[0])
        frame = rig.camera.read()
        mp = detect_marker(frame.rgb, frame.K, cal.marker_length, depth=frame.depth, rng=ep.rng)
        T_W_M = rig.arm.pose() @ cal.T_E_camera @ mp.T_C_M
        out["vision"] = _angle_deg(T_W_M[:3, 2], truth)
        ep.move("approach", T_W_M @ cal.T_M_T @ se3.make(p=[0.0, 0.0, -cfg.strategy.pre_contact_offset]))
        f_W = force_contact(ep)
        if f_W is not None:
            out["force"] = _angle_deg(f_W, truth)  # the surface pushes the tool along its normal
        frames = ep.readings()
        touching = ep.touching(frames)
        if touching:
            f = frames[touching[0]]
            plane = estimate_contact_plane(ep.contact_mask(f), rig.cell.sensor_model, rng=ep.rng)
            T_W_C = rig.arm.pose() @ f.T_E_C
            out["tactile"] = _angle_deg(T_W_C[:3, :3] @ plane.normal, truth)
    except Exception as exc:  # a failed modality is recorded, the sweep goes on
        out["error"] = f"{type(exc).__name__}: {exc}"
    finally:
        rig.close()
    return out
