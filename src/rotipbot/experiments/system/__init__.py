"""The paper's system experiments (Tables II, III, IV, VI, the fabrics and the perception in
the loop) as simulated episodes: one module per bench, each with its jobs, its summary and its
figure; ``runner`` runs and stores the episodes, ``report`` writes them up."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rotipbot.experiments.system import ablation, contact, fabrics, feeding, grasp, perception


@dataclass(frozen=True)
class Bench:
    """A system bench: its episodes (``jobs(quick, seed, perception, reps)``), what they add up to
    (``summarise(jobs, results)``) and its figure (``plot(summary, path)``)."""

    jobs: Callable[..., list[tuple[str, Any]]]
    summarise: Callable[[list[tuple[str, Any]], list[dict[str, Any]]], dict[str, Any]]
    plot: Callable[[dict[str, Any], Path], Any]


BENCHES = {
    "contact": Bench(contact.contact_jobs, contact.summarise_contact, contact.plot_contact),
    "feeding": Bench(feeding.feeding_jobs, feeding.summarise_feeding, feeding.plot_feeding),
    "grasp": Bench(grasp.grasp_jobs, grasp.summarise_grasp, grasp.plot_grasp),
    "ablation": Bench(ablation.ablation_jobs, ablation.summarise_ablation, ablation.plot_ablation),
    "fabrics": Bench(fabrics.fabrics_jobs, fabrics.summarise_fabrics, fabrics.plot_fabrics),
    "perception": Bench(
        perception.perception_jobs, perception.summarise_perception, perception.plot_perception
    ),
}
