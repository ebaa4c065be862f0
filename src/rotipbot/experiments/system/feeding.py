"""Table III: seconds per sheet with and without the continuous adjustment."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rotipbot.control.episode import Strategy
from rotipbot.experiments.figures import pyplot, save_figure
from rotipbot.experiments.paper import (
    PAPER_TABLE_III,
)
from rotipbot.experiments.system.outcomes import mean_or_nan
from rotipbot.experiments.system.runner import repetitions
from rotipbot.sim.episode import (
    DEFAULT_PERCEPTION,
    EpisodeConfig,
)


def feeding_jobs(
    quick: bool, seed: int = 0, perception: str = DEFAULT_PERCEPTION, reps: int | None = None
) -> list[tuple[str, Any]]:
    n = 8 if quick else 15
    reps = repetitions(reps, 1 if quick else 3)
    return [
        (
            "episode",
            EpisodeConfig(
                n_sheets=n,
                target=n,
                strategy=Strategy(continuous_adjustment=ca),
                perception=perception,
                seed=seed + r,
            ),
        )
        for r in range(reps)
        for ca in (True, False)
    ]


def summarise_feeding(jobs: list[tuple[str, Any]], results: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for (_, cfg), res in zip(jobs, results):
        name = "w/ CA" if cfg.strategy.continuous_adjustment else "w/o CA"
        t = [0.0, *res["fed_at_s"]]  # ground truth: when each edge passed the active tip
        out.setdefault(name, {"per_sheet_s": [], "fed": [], "counted": [], "aborts": []})
        out[name]["per_sheet_s"].append(np.diff(t).tolist())
        out[name]["counted"].append(res["counted"])
        out[name]["fed"].append(res["grasped"])
        if res["aborted"]:
            out[name]["aborts"].append(res["aborted"])
    for v in out.values():
        v["by_pages"] = {}
        for lo in range(1, 16, 3):
            xs = [p[i] for p in v["per_sheet_s"] for i in range(lo - 1, lo + 2) if i < len(p)]
            if xs:
                v["by_pages"][f"{lo}-{lo + 2}"] = {
                    "mean_s": mean_or_nan(xs),
                    "std_s": float(np.std(xs)),
                    "n": len(xs),
                }
    return {"variants": out, "paper": PAPER_TABLE_III}


def plot_feeding(result: dict[str, Any], path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for k, (name, v) in enumerate(result["variants"].items()):
        per = v["per_sheet_s"]
        n = max((len(p) for p in per), default=0)
        data = [[p[i] for p in per if len(p) > i] for i in range(n)]
        if data:
            ax.boxplot(
                data,
                positions=np.arange(1, n + 1) + (k - 0.5) * 0.35,
                widths=0.3,
                patch_artist=True,
                boxprops={"facecolor": f"C{k}"},
                manage_ticks=False,
            )
            ax.plot([], [], color=f"C{k}", lw=6, label=name)
    ax.set(xlabel="sheet", ylabel="feed time (s)", title="Feed time per sheet (Table III / Fig. 12)")
    ax.legend()
    return save_figure(fig, path, dpi=110)
