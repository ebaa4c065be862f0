"""Sec. V-D-3: single- and multi-layer fabric grasps and the failure cases."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rotipbot.control.episode import Strategy
from rotipbot.experiments.figures import bar_figure
from rotipbot.experiments.system.outcomes import mean_or_nan
from rotipbot.experiments.system.runner import repetitions
from rotipbot.sim.episode import (
    DEFAULT_PERCEPTION,
    EpisodeConfig,
)

FABRICS = (
    "silk",
    "cotton",
    "felt",
    "denim",
    "cotton-high-friction",
    "printer-wrinkled",
)  # the last two: the paper's failure cases


def fabrics_jobs(
    quick: bool, seed: int = 0, perception: str = DEFAULT_PERCEPTION, reps: int | None = None
) -> list[tuple[str, Any]]:
    """Single-layer (1 of 3) and multi-layer (3 of 5) grasps of each fabric and failure case."""
    reps = repetitions(reps, 1 if quick else 5)
    strategy = Strategy(
        feed_timeout_s=12.0 if quick else 40.0
    )  # a layer that does not move within it will not
    return [
        (
            "episode",
            EpisodeConfig(
                material=m, n_sheets=n, target=t, strategy=strategy, perception=perception, seed=seed + r
            ),
        )
        for r in range(reps)
        for m in FABRICS
        for n, t in ((3, 1), (5, 3))
    ]


def summarise_fabrics(jobs: list[tuple[str, Any]], results: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for (_, cfg), res in zip(jobs, results):
        key = "single" if cfg.target == 1 else "multi"
        c = out.setdefault(cfg.material, {}).setdefault(key, {"sr": [], "aborts": []})
        c["sr"].append(res["success_rate"])
        if res["aborted"]:
            c["aborts"].append(res["aborted"])
    for by in out.values():
        for k, c in by.items():
            by[k] = {"sr": mean_or_nan(c["sr"]), "episodes": len(c["sr"]), "aborts": c["aborts"]}
    return {
        "materials": out,
        "paper": "fabrics: single layer near 100 %; multi-layer hard with varying thickness and high "
        "inter-layer friction; high-friction layers and wrinkled paper fail",
    }


def plot_fabrics(result: dict[str, Any], path: Path) -> Path:
    ms = result["materials"]
    return bar_figure(
        path,
        list(ms),
        {k: [by.get(k, {}).get("sr", np.nan) for by in ms.values()] for k in ("single", "multi")},
        ylabel="SR",
        title="Fabrics and the failure cases (Sec. V-D-3)",
        width=8.0,
    )
