"""Table VI: the ablation (no CA, no tactile adjustment, rigid tips, a TacRot-like tip)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from rotipbot.control.episode import Strategy
from rotipbot.experiments.figures import bar_figure
from rotipbot.experiments.paper import (
    PAPER_TABLE_VI,
)
from rotipbot.experiments.system.grasp import SPARE_SHEETS
from rotipbot.experiments.system.outcomes import mean_or_nan, outcomes
from rotipbot.experiments.system.runner import repetitions
from rotipbot.sim.episode import (
    DEFAULT_PERCEPTION,
    EpisodeConfig,
)

_NOISY = Strategy(vision_noise_deg=5.0, feed_timeout_s=20.0)  # Table II's orientation error
ABLATIONS = {
    "RoTipBot": ("rotip", _NOISY),
    "RoTipBot (+1 mm vision translation error)": (
        "rotip",
        replace(_NOISY, vision_noise_mm=1.0),
    ),  # Table II's full vision error
    "TAS (no CA)": ("rotip", replace(_NOISY, continuous_adjustment=False)),
    "S (no TA, no CA)": ("rotip", replace(_NOISY, continuous_adjustment=False, tactile_adjustment=False)),
    "rigid tips": (
        "rigid",
        replace(_NOISY, continuous_adjustment=False, tactile_adjustment=False),
    ),  # case 4: no skin, no TA, no CA
    "TacRot-like (+-720 deg)": ("tacrot", _NOISY),
}


def ablation_jobs(
    quick: bool, seed: int = 0, perception: str = DEFAULT_PERCEPTION, reps: int | None = None
) -> list[tuple[str, Any]]:
    """10 sheets (8 quick: still more than the +-720 deg tip can feed) per episode."""
    n = 8 if quick else 10
    reps = repetitions(reps, 2 if quick else 10)
    return [
        (
            "episode",
            EpisodeConfig(
                n_sheets=n + SPARE_SHEETS, target=n, tip=tip, strategy=s, perception=perception, seed=seed + r
            ),
        )
        for r in range(reps)
        for tip, s in ABLATIONS.values()
    ]


def summarise_ablation(jobs: list[tuple[str, Any]], results: list[dict[str, Any]]) -> dict[str, Any]:
    rows: dict[str, Any] = {}
    for (_, cfg), res in zip(jobs, results):
        name = next(k for k, (tip, s) in ABLATIONS.items() if tip == cfg.tip and s == cfg.strategy)
        rows.setdefault(name, []).append(res)
    out = {}
    for name, rs in rows.items():
        out[name] = {
            "sr": mean_or_nan([r["success_rate"] for r in rs]),
            "episodes": len(rs),
            "aborts": [r["aborted"] for r in rs if r["aborted"]],
            "paper_sr": PAPER_TABLE_VI.get(name),
            **outcomes(rs),
        }
    return {"variants": out}


def plot_ablation(result: dict[str, Any], path: Path) -> Path:
    vs = result["variants"]
    return bar_figure(
        path,
        list(vs),
        {"SR": [v["sr"] for v in vs.values()], "exact grasps": [v["exact"] for v in vs.values()]},
        {"SR": [v["paper_sr"] for v in vs.values()]},
        ylabel="share of episodes / SR",
        title="Ablation (Table VI)",
        width=8.0,
    )
