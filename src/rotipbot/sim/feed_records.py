"""Recorded feedings for replaying counters offline.

Each episode is steered by one perception while the other runs in its shadow on the same
active-tip frames. Steered by the oracle, the episode feeds sheet after sheet to its
target; steered by the learned perception, it is the episode as it runs in the loop (the
continuous adjustment moves when the learned counts come), with the oracle's edges beside
it to show where its counts came from. Per feed frame the record keeps both perceptions'
edge positions along the feed and the true number of sheets fed (the simulator's), so
that a counter can be scored at every sheet in seconds, without rerunning the simulation.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rotipbot._atomic import write_json
from rotipbot.control.episode import Strategy
from rotipbot.exceptions import InvalidInputError
from rotipbot.hardware.interfaces import TactileFrame
from rotipbot.materials import get_material
from rotipbot.perception.counting import along_feed
from rotipbot.perception.pipeline import ShadowPerception
from rotipbot.sim.cell import DEFAULT_TIMESTEP, check_timestep
from rotipbot.sim.devices import TactileTruth
from rotipbot.sim.edge_frames import map_episodes
from rotipbot.sim.episode import (
    EpisodeConfig,
    build_episode,
    cell_sensor,
    make_perception,
    without_unkeyed_step,
)
from rotipbot.tactile.datasets import Progress

RECORD_VERSION = 2  # bump when a record's content changes meaning
SCORE_FLOOR = 0.05  # the learned shadow's edges are kept down to this score (replayed at any higher one)
STEERS = ("oracle", "learned")


@dataclass(frozen=True)
class FeedRecordConfig:
    materials: tuple[str, ...] = ("printer", "coated", "plastic")
    seeds: tuple[int, ...] = (1, 2)
    n_sheets: int = 15
    target: int = 10
    speed_deg_s: float = 90.0
    edges: str | None = None  # the learned perception's sheet-end finder (.onnx); None: the shipped one
    timestep: float = DEFAULT_TIMESTEP  # the episodes' physics step (s)

    def to_dict(self) -> dict[str, Any]:
        """As a record keeps it; without ``edges`` for the shipped finder and without a 1 ms
        step, as records did before there was a choice."""
        d = json.loads(json.dumps(asdict(self)))
        if d["edges"] is None:
            del d["edges"]
        return without_unkeyed_step(d)

    def __post_init__(self) -> None:
        check_timestep(self.timestep)
        if not self.materials or not self.seeds:
            raise InvalidInputError("give at least one material and one seed")
        if self.edges is not None and not Path(self.edges).is_file():
            raise InvalidInputError(f"edges: no sheet-end model at {self.edges}")
        for m in self.materials:
            get_material(m)  # names the known materials when unknown
        if not 1 <= self.target <= self.n_sheets:
            raise InvalidInputError(f"target must be 1..n_sheets, got {self.target} of {self.n_sheets}")


def record_name(material: str, seed: int, steer: str = "oracle") -> str:
    return f"{material}_{seed:03d}" + ("" if steer == "oracle" else f"_{steer}-steered")


def _record(
    out: Path, cfg: FeedRecordConfig, j: int, job: tuple[str, int, str, dict[str, Any]]
) -> dict[str, Any]:
    material, seed, steer, code = job
    path = out / "feedings" / f"{record_name(material, seed, steer)}.json"
    if path.is_file():  # resumed, unless it was recorded by other code or for another feeding
        kept = json.loads(path.read_text())
        if (
            kept.get("version") == RECORD_VERSION
            and kept.get("config") == cfg.to_dict()
            and kept.get("code", {}) == code
        ):
            return kept
    (shadowed,) = set(STEERS) - {steer}
    ep_cfg = EpisodeConfig(
        material=material,
        n_sheets=cfg.n_sheets,
        target=cfg.target,
        strategy=Strategy(roll_speed_deg_s=cfg.speed_deg_s),
        perception=steer,
        edges=cfg.edges if steer == "learned" else None,
        seed=seed,
        timestep=cfg.timestep,
    )
    rig, ep, views = build_episode(ep_cfg)
    shadow = ShadowPerception(
        ep.perception,
        make_perception(shadowed, rig, cfg.edges if shadowed == "learned" else None),
        SCORE_FLOOR if shadowed == "learned" else None,
    )
    ep.perception = shadow
    fed: dict[float, int] = {}

    def truth(frame: TactileFrame, _: TactileTruth) -> None:  # the sheets fed when each frame was taken
        fed[frame.timestamp] = rig.cell.sheets_between_fingers()

    cell_sensor(rig, "active").listeners.append(truth)
    try:
        res = ep.run(views, rig.cell.material.thickness)
    finally:
        rig.close()
    frames = []
    for f in ep.log.feed_frames:
        px = shadow.shadowed.get(f.timestamp, np.zeros((0, 2)))
        frame: dict[str, Any] = {
            "t": f.timestamp,
            "fed": fed.get(f.timestamp, 0),
            steer: list(f.edges),
            shadowed: along_feed(rig.cell.sensor_model, px[:, :2], f.feed_dir_C)[:, 0].tolist(),
        }
        if px.shape[1] == 3:  # scored edges: the scores of those along_feed keeps (on the membrane)
            on = rig.cell.sensor_model.backproject(px[:, :2]).valid
            frame[f"{shadowed}_scores"] = px[on, 2].tolist()
        frames.append(frame)
    record = {
        "version": RECORD_VERSION,
        "material": material,
        "seed": seed,
        "steer": steer,
        "code": code,
        "config": cfg.to_dict(),
        "step_m": ep.counter.step if ep.counter is not None else None,
        "counted": res["counted"],
        "aborted": res["aborted"],
        "frames": frames,
    }
    write_json(path, record)
    return json.loads(path.read_text())  # as a resumed run reads it


def record_feedings(
    out: Path,
    cfg: FeedRecordConfig = FeedRecordConfig(),
    workers: int = 1,
    progress: Progress = lambda x: x,
    steer: str = "oracle",
    code: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """``out/feedings/<record_name>.json`` for each material and seed, steered by ``steer``
    (the perception that decides; the other one is its shadow); resumes (records already
    written with this version, config and ``code`` are kept, others recorded again).
    ``code``: what the perceptions in the record compute, as the caller identifies it (the
    models' digest; for a learned-steered feeding also the counter's version)."""
    if steer not in STEERS:
        raise InvalidInputError(f"steer must be one of {', '.join(STEERS)}, got {steer!r}")
    jobs = [(m, s, steer, code or {}) for m in cfg.materials for s in cfg.seeds]
    return map_episodes(_record, out, cfg, jobs, workers, progress)
