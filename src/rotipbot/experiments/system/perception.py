"""The perception in the loop: the same episodes with the oracle, the learned models and learned contact with oracle edges."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from rotipbot.experiments.figures import bar_figure
from rotipbot.experiments.system.outcomes import fed_together, mean_or_nan
from rotipbot.experiments.system.runner import repetitions
from rotipbot.perception.counting import FEED_MERGE_M
from rotipbot.sensor.calibration import load_calibration
from rotipbot.sim.episode import (
    PERCEPTIONS,
    EpisodeConfig,
)


def perception_jobs(
    quick: bool, seed: int = 0, perception: str | None = None, reps: int | None = None
) -> list[tuple[str, Any]]:
    """The same episodes with each perception: the oracle, the shipped models, and the
    learned contact with the oracle's edges (which tells a segmentation failure from a
    detection one); ``perception``: only the oracle and that one. Target 10 from 15 sheets,
    0 deg."""
    n, target = (8, 5) if quick else (15, 10)
    reps = repetitions(reps, 1 if quick else 10)
    which = PERCEPTIONS if perception is None else tuple(dict.fromkeys(("oracle", perception)))
    return [
        ("episode", EpisodeConfig(material=m, n_sheets=n, target=target, perception=p, seed=seed + r))
        for r in range(reps)
        for p in which
        for m in ("printer", "coated", "plastic")
    ]


def together_within_s(cfg: EpisodeConfig) -> float:
    """How soon after the sheet before a sheet's end must follow to lie within the feed
    counter's merge radius of it at the episode's roll speed (about 0.13 s at 90 deg/s)."""
    surface_speed = math.radians(cfg.strategy.roll_speed_deg_s) * load_calibration().membrane.radius
    return FEED_MERGE_M / surface_speed


def summarise_perception(jobs: list[tuple[str, Any]], results: list[dict[str, Any]]) -> dict[str, Any]:
    """Per perception and material: SR, exact grasps, PPM, and per episode the sheets fed
    (truth), counted and grasped, and how many of the fed ones came two or more at a time,
    too close to be counted apart (``together``)."""
    rows: dict[str, Any] = {}
    for (_, cfg), res in zip(jobs, results):
        c = rows.setdefault(cfg.perception, {}).setdefault(
            cfg.material,
            {
                "sr": [],
                "exact": [],
                "ppm": [],
                "aborts": [],
                "fed": [],
                "counted": [],
                "grasped": [],
                "wall_s": [],
                "robot_s": [],
                "together": [],
            },
        )
        for k, v in (
            ("fed", len(res["fed_at_s"])),
            ("counted", res["counted"]),
            ("grasped", res["grasped"]),
            ("wall_s", res["wall_s"]),
            ("robot_s", res["robot_time_s"]),
            ("together", fed_together(res["fed_at_s"], together_within_s(cfg))),
        ):
            c[k].append(v)
        if res.get("press"):  # pressed at all: the wrist's estimate against the tips' true normal force
            c.setdefault("press_error_N", []).append(res["press"]["error_N"])
        c["sr"].append(res["success_rate"])
        c["exact"].append(float(res["grasped"] == cfg.target))
        c["ppm"].append(res["ppm"])
        if res["aborted"]:
            c["aborts"].append(res["aborted"])
    for by in rows.values():
        for mat, c in by.items():
            by[mat] = {
                "sr": mean_or_nan(c["sr"]),
                "exact": mean_or_nan(c["exact"]),
                "ppm": mean_or_nan(c["ppm"]),
                "episodes": len(c["sr"]),
                "aborts": c["aborts"],
                "fed": c["fed"],
                "counted": c["counted"],
                "grasped": c["grasped"],
                "together": c["together"],
                "wall_per_robot_s": sum(c["wall_s"]) / max(sum(c["robot_s"]), 1e-9),
                "press_error_N": c.get("press_error_N", []),
            }
    return {"perception": rows, "target": jobs[0][1].target if jobs else None}


def plot_perception(result: dict[str, Any], path: Path) -> Path:
    rows = result["perception"]
    mats = [m for m in ("printer", "coated", "plastic") if any(m in by for by in rows.values())]
    return bar_figure(
        path,
        mats,
        {p: [by.get(m, {}).get("sr", np.nan) for m in mats] for p, by in rows.items()},
        ylabel="SR",
        title=f"Perception in the loop, target {result['target']}",
    )
