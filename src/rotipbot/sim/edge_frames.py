"""Edge-detector training frames from simulated feeding (Sec. IV-C).

The analytic scenes of ``rotipbot.tactile.datasets`` press flat sheet steps into the tip;
in the simulator the fed sheets bend round the active tip and wrap it in wide, shaded
lobes that those scenes never show, so a detector trained on them alone misses edges in
the loop. These frames are the active tip's full-resolution readings during simulated
episodes, rendered by the same optical model, labelled from the simulator's per-pixel
sheet ids, and written into the same YOLO dataset.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rotipbot.control.episode import Strategy
from rotipbot.sensor.calibration import load_calibration
from rotipbot.sim.cell import CellConfig
from rotipbot.sim.episode import EpisodeConfig, run_sim_episode
from rotipbot.tactile.datasets import Progress, write_edge_manifest, write_window
from rotipbot.tactile.optics import load_optics
from rotipbot.tactile.render import TactileRenderer


@dataclass(frozen=True)
class SimEdgeSetConfig:
    materials: tuple[str, ...] = ("printer", "coated", "plastic")
    episodes: int = 4  # per material and speed
    speeds_deg_s: tuple[float, ...] = (90.0, 180.0)
    n_sheets: int = 6
    target: int = 4
    every: int = 2  # keep every k-th reading that touches: neighbours at 30 Hz are near copies
    centre_jitter_px: float = 40.0
    val_fraction: float = 0.25
    seed: int = 0


def write_sim_edge_set(out: Path, cfg: SimEdgeSetConfig = SimEdgeSetConfig(), progress: Progress = lambda x: x) -> dict[str, Any]:
    """Adds ``sim_*`` frames to the YOLO dataset in ``out`` (split by episode)."""
    rng = np.random.default_rng(cfg.seed)
    jobs = [(m, s, q) for m in cfg.materials for s in cfg.speeds_deg_s for q in range(cfg.episodes)]
    counts = {"train": 0, "val": 0}
    model = load_calibration(CellConfig().sensor)  # the simulated tips' sensor
    renderer = TactileRenderer(model, load_optics(model.name))
    outcomes = []
    for j, (material, speed, q) in enumerate(progress(jobs)):
        split = "val" if q < int(round(cfg.episodes * cfg.val_fraction)) else "train"
        touching = 0

        def record(r: Any) -> None:  # runs inside this iteration's episode only
            nonlocal touching
            if not (r.depth > 0).any():
                return
            touching += 1
            if touching % cfg.every:
                return
            frame = renderer.render(r.depth, r.object_id, spin_rate=math.radians(speed), rng=rng)
            if frame.mask.any():
                write_window(out, split, f"sim_{material}_{int(speed)}_{q:03d}_{touching:04d}", frame.image, frame.boxes, frame.mask, rng, cfg.centre_jitter_px)
                counts[split] += 1

        ep_cfg = EpisodeConfig(material=material, n_sheets=cfg.n_sheets, target=cfg.target, strategy=Strategy(roll_speed_deg_s=speed), seed=cfg.seed * 1000 + j)
        res = run_sim_episode(ep_cfg, on_active_tactile=record)
        outcomes.append({"material": material, "speed_deg_s": speed, "seed": ep_cfg.seed, "counted": res["counted"], "aborted": res["aborted"]})
    return write_edge_manifest(out, {"source": "sim", "counts": counts, "config": asdict(cfg), "episodes": outcomes})
