"""Table II: two-finger contact by method."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rotipbot.control.baselines import CONTACT_METHODS
from rotipbot.experiments.figures import bar_figure
from rotipbot.experiments.paper import (
    PAPER_TABLE_II,
)
from rotipbot.experiments.system.outcomes import mean_or_nan
from rotipbot.experiments.system.runner import repetitions
from rotipbot.sim.episode import DEFAULT_PERCEPTION, ContactTrial


def contact_jobs(
    quick: bool, seed: int = 0, perception: str = DEFAULT_PERCEPTION, reps: int | None = None
) -> list[tuple[str, Any]]:
    trials = repetitions(reps, 4 if quick else 20)
    return [
        ("contact", ContactTrial(m, seed + t, perception=perception))
        for t in range(trials)
        for m in CONTACT_METHODS
    ]


def summarise_contact(jobs: list[tuple[str, Any]], results: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for (_, (method, *_)), res in zip(jobs, results):
        out.setdefault(method, []).append(res)
    return {
        "methods": {
            m: {
                "one_finger_sr": mean_or_nan([r["one_finger"] for r in rs]),
                "two_finger_sr": mean_or_nan([r["two_finger"] for r in rs]),
                "trials": len(rs),
                "paper": PAPER_TABLE_II.get(m),
            }
            for m, rs in out.items()
        },
        "vision_noise_deg": 5.0,
    }


def plot_contact(result: dict[str, Any], path: Path) -> Path:
    ms = result["methods"]
    return bar_figure(
        path,
        list(ms),
        {
            "one finger": [r["one_finger_sr"] for r in ms.values()],
            "two fingers": [r["two_finger_sr"] for r in ms.values()],
        },
        {
            "one finger": [r["paper"] and r["paper"][0] for r in ms.values()],
            "two fingers": [r["paper"] and r["paper"][1] for r in ms.values()],
        },
        ylabel="contact SR",
        title=f"Contact reached, {result['vision_noise_deg']:g} deg vision noise (Table II)",
    )
