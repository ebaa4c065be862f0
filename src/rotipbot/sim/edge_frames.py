"""Edge-detector training frames from simulated feeding (Sec. IV-C).

The analytic scenes of ``rotipbot.tactile.datasets`` press flat sheet steps into the tip;
in the simulator the fed sheets bend round the active tip and wrap it in wide, shaded
lobes that those scenes never show, so a detector trained on them alone misses edges in
the loop. These frames are the active tip's images during simulated episodes (rendered
by the simulated sensor itself, as the strategy sees them), labelled from the ground
truth behind each frame, and written into the same YOLO dataset.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from rotipbot.control.episode import Strategy
from rotipbot.hardware.interfaces import TactileFrame
from rotipbot.sim.devices import TactileTruth
from rotipbot.sim.episode import EpisodeConfig, run_sim_episode
from rotipbot.tactile.datasets import Progress, write_edge_manifest, write_window
from rotipbot.tactile.render import sheet_boxes


@dataclass(frozen=True)
class SimEdgeSetConfig:
    materials: tuple[str, ...] = ("printer", "coated", "plastic")
    episodes: int = 4  # per material and speed
    speeds_deg_s: tuple[float, ...] = (90.0, 180.0)
    n_sheets: int = 6
    target: int = 4
    every: int = 3  # keep every k-th frame that touches: neighbours at 30 Hz are near copies
    centre_jitter_px: float = 40.0
    val_fraction: float = 0.25
    seed: int = 0


def write_sim_edge_set(
    out: Path, cfg: SimEdgeSetConfig = SimEdgeSetConfig(), progress: Progress = lambda x: x
) -> dict[str, Any]:
    """Adds ``sim_*`` frames to the YOLO dataset in ``out`` (split by episode)."""
    rng = np.random.default_rng(cfg.seed)
    jobs = [(m, s, q) for m in cfg.materials for s in cfg.speeds_deg_s for q in range(cfg.episodes)]
    counts = {"train": 0, "val": 0}
    outcomes = []
    for j, (material, speed, q) in enumerate(progress(jobs)):
        split = "val" if q < int(round(cfg.episodes * cfg.val_fraction)) else "train"
        touching = 0

        def record(
            frame: TactileFrame, truth: TactileTruth
        ) -> None:  # runs inside this iteration's episode only
            nonlocal touching
            if not (truth.depth > 1e-5).any():
                return
            touching += 1
            if touching % cfg.every:
                return
            h, w = frame.image.shape[:2]
            mask = cv2.resize(
                (truth.depth > 1e-5).astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST
            ).astype(bool)
            boxes = sheet_boxes(cv2.resize(truth.object_id, (w, h), interpolation=cv2.INTER_NEAREST), mask)
            write_window(
                out,
                split,
                f"sim_{material}_{int(speed)}_{q:03d}_{touching:04d}",
                frame.image,
                boxes,
                mask,
                rng,
                cfg.centre_jitter_px,
            )
            counts[split] += 1

        # the oracle runs these episodes: the frames are the sensor's whatever perception counts
        ep_cfg = EpisodeConfig(
            material=material,
            n_sheets=cfg.n_sheets,
            target=cfg.target,
            strategy=Strategy(roll_speed_deg_s=speed),
            perception="oracle",
            seed=cfg.seed * 1000 + j,
        )
        res = run_sim_episode(ep_cfg, on_active_tactile=record)
        outcomes.append(
            {
                "material": material,
                "speed_deg_s": speed,
                "seed": ep_cfg.seed,
                "counted": res["counted"],
                "aborted": res["aborted"],
            }
        )
    return write_edge_manifest(
        out, {"source": "sim", "counts": counts, "config": asdict(cfg), "episodes": outcomes}
    )
