"""Table IV: RoTipBot against the state of the art (and without counting, one sheet per closure)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rotipbot.control.episode import Strategy
from rotipbot.experiments.figures import grouped_bars, pyplot, save_figure
from rotipbot.experiments.paper import (
    GRASP_REFERENCE,
    PAPER_TABLE_IV,
)
from rotipbot.experiments.system.outcomes import mean_or_nan, outcomes
from rotipbot.experiments.system.runner import repetitions
from rotipbot.sim.episode import (
    DEFAULT_PERCEPTION,
    EpisodeConfig,
)

GRASP_METHODS = ("RoTipBot", "RoTipBot (w/o counting)", "single sheet per closure")
# The stack holds more sheets than the target (the paper grasps ten pages from a stack), so a
# miscount grasps too many or too few instead of running out of sheets to feed.
SPARE_SHEETS = 5


def grasp_jobs(
    quick: bool, seed: int = 0, perception: str = DEFAULT_PERCEPTION, reps: int | None = None
) -> list[tuple[str, Any]]:
    """Each method x material x tilt; the single-sheet baseline (FlipBot / Flex&Flip are
    limited to one page per grasp closure) grasps one sheet per episode."""
    n = 3 if quick else 10
    reps = repetitions(reps, 1 if quick else 10)
    tilts = (0.0, 60.0) if quick else (0.0, 30.0, 60.0)
    strategies = {
        "RoTipBot": (Strategy(), n),
        "RoTipBot (w/o counting)": (Strategy(counting=False), n),
        "single sheet per closure": (Strategy(), 1),
    }
    return [
        (
            "episode",
            EpisodeConfig(
                material=material,
                n_sheets=n + SPARE_SHEETS,
                target=target,
                stand_tilt_deg=tilt,
                strategy=strategy,
                perception=perception,
                seed=seed + r,
            ),
        )
        for r in range(reps)
        for strategy, target in strategies.values()
        for material in ("printer", "coated", "plastic")
        for tilt in tilts
    ]


def summarise_grasp(jobs: list[tuple[str, Any]], results: list[dict[str, Any]]) -> dict[str, Any]:
    rows: dict[str, Any] = {m: {} for m in GRASP_METHODS}
    every: dict[str, list[dict[str, Any]]] = {m: [] for m in GRASP_METHODS}
    for (_, cfg), res in zip(jobs, results):
        name = _method_of(cfg)
        rows[name].setdefault(cfg.material, {}).setdefault(str(int(cfg.stand_tilt_deg)), []).append(res)
        every[name].append(res)
    for name, by_mat in rows.items():
        for mat, by_tilt in by_mat.items():
            for tilt, rs in by_tilt.items():
                by_tilt[tilt] = {
                    "sr": mean_or_nan([r["success_rate"] for r in rs]),
                    "ppm": mean_or_nan([r["ppm"] for r in rs]),
                    "episodes": len(rs),
                    **outcomes(rs),
                }
    totals = {
        name: {"sr": mean_or_nan([r["success_rate"] for r in rs]), "episodes": len(rs), **outcomes(rs)}
        for name, rs in every.items()
        if rs
    }
    return {"methods": rows, "totals": totals, "paper": PAPER_TABLE_IV}


def plot_grasp(result: dict[str, Any], path: Path) -> Path:
    """SR and PPM per material and tilt; the lines: the paper's numbers (FlipBot's as
    reported beside the single-sheet baseline)."""
    plt = pyplot()
    rows, paper = result["methods"], result["paper"]
    cells = sorted(
        {(mat, t) for by in rows.values() for mat, bt in by.items() for t in bt},
        key=lambda c: (("printer", "coated", "plastic").index(c[0]), int(c[1])),
    )
    groups = [f"{mat} {t} deg" for mat, t in cells]
    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for ax, key, label in zip(axes, ("sr", "ppm"), ("SR", "pages per minute")):
        grouped_bars(
            ax,
            groups,
            {m: [by.get(mat, {}).get(t, {}).get(key, np.nan) for mat, t in cells] for m, by in rows.items()},
            {
                m: [paper.get(GRASP_REFERENCE[m], {}).get(t, {}).get(mat, {}).get(key) for mat, t in cells]
                for m in rows
            },
        )
        ax.set(ylabel=label)
    axes[0].set(ylim=(0, 1.1), title="Against the state of the art (Table IV)")
    return save_figure(fig, path, dpi=110)


def _method_of(cfg: EpisodeConfig) -> str:
    if cfg.target == 1:
        return "single sheet per closure"
    return "RoTipBot" if cfg.strategy.counting else "RoTipBot (w/o counting)"
