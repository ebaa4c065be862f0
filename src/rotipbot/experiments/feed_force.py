"""How the feed depends on the active tip's normal force: the mechanism behind Table III.

Without the continuous adjustment, every fed sheet leaves the active tip one thickness higher
above what is left of the stack, and the tip's elastomer unloads by its stiffness times that
thickness. Whether the feed then slows (the paper: 1.14 -> 1.78 s per sheet, none fed beyond
six) depends on two numbers this bench measures in the simulated cell: the seconds per sheet
at a fixed normal force, and the force the active tip loses per sheet fed while the arm holds
its pose (a press-and-roll with no adjustment, as ``w/o CA``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rotipbot.experiments.figures import pyplot, save_figure
from rotipbot.experiments.provenance import write_result
from rotipbot.sim.cell import CellConfig, TipSpec
from rotipbot.sim.scenarios import PressRoll, SimRig, press, roll


@dataclass(frozen=True)
class FeedForceConfig:
    forces: tuple[float, ...] = (4.0, 2.0, 1.0, 0.5)  # N per tip, pressed and then held by pose
    n_sheets: int = 10
    roll_time: float = 8.0  # six sheets at 4 N: the unloading is fitted over them
    roll_speed: float = math.radians(90.0)
    material: str = "printer"
    seed: int = 0
    tip: TipSpec = field(default_factory=TipSpec)  # a stiffer skin unloads faster per fed sheet


def feed_at_force(cfg: FeedForceConfig, force: float) -> dict[str, Any]:
    """Press both tips to ``force``, then roll with the pose held: when each sheet was fed, and
    the active tip's normal force (along the stack's normal) while ``n`` sheets were fed."""
    rig = SimRig.create(CellConfig(material=cfg.material, n_sheets=cfg.n_sheets, tip=cfg.tip, seed=cfg.seed))
    try:
        p = PressRoll(normal_force=force, roll_time=cfg.roll_time, roll_speed=cfg.roll_speed)
        press(rig, p)
        cell = rig.cell
        n_W, t0 = cell.layout.T_W_S[:3, 2], cell.time
        fed_at: list[float] = []
        by_fed: dict[int, list[float]] = {}

        def sample(r: SimRig) -> None:
            n = r.cell.sheets_between_fingers()
            if n > len(fed_at):
                fed_at.extend([r.cell.time - t0] * (n - len(fed_at)))
            by_fed.setdefault(n, []).append(float(r.cell.tip_contact_force("active") @ n_W))

        roll(rig, p, on_step=sample)
        return {
            "force_n": force,
            "fed_at_s": fed_at,
            "per_sheet_s": np.diff([0.0, *fed_at]).tolist(),
            "open_s": cfg.roll_time - (fed_at[-1] if fed_at else 0.0),  # since the last sheet, none since
            "active_force_by_fed_n": {str(n): float(np.mean(f)) for n, f in sorted(by_fed.items())},
        }
    finally:
        rig.close()


def run_feed_force(
    cfg: FeedForceConfig = FeedForceConfig(),
    progress: Callable[[Iterable[Any]], Iterable[Any]] = lambda x: x,
) -> dict[str, Any]:
    runs = [feed_at_force(cfg, f) for f in progress(list(cfg.forces))]
    top = max(runs, key=lambda r: r["force_n"])  # the paper's press: the unloading is read there
    levels = {int(n): f for n, f in top["active_force_by_fed_n"].items()}
    ns = sorted(levels)
    slope = float(np.polyfit(ns, [levels[n] for n in ns], 1)[0]) if len(ns) > 1 else float("nan")
    return {
        "runs": runs,
        "mean_s_per_sheet": {
            str(r["force_n"]): float(np.mean(r["per_sheet_s"])) if r["per_sheet_s"] else None for r in runs
        },
        "unloading_n_per_sheet": -slope,
        "config": asdict(cfg),
    }


def plot_feed_force(result: dict[str, Any], path: Path) -> Path:
    plt = pyplot()
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(10, 3.8))
    fed = [(r["force_n"], result["mean_s_per_sheet"][str(r["force_n"])]) for r in result["runs"]]
    fed = [(f, s) for f, s in fed if s is not None]  # a press too light to feed one sheet
    a0.plot([f for f, _ in fed], [s for _, s in fed], "o-")
    a0.set(xlabel="active tip's normal force (N)", ylabel="s per sheet fed", title="Feed rate vs press")
    top = max(result["runs"], key=lambda r: r["force_n"])
    levels = top["active_force_by_fed_n"]
    a1.plot([int(n) for n in levels], list(levels.values()), "o-")
    a1.set(
        xlabel="sheets fed (pose held, no CA)",
        ylabel="active tip's normal force (N)",
        title=f"Unloading: {result['unloading_n_per_sheet']:.2f} N per sheet",
    )
    return save_figure(fig, path, dpi=110)


def write_feed_force(result: dict[str, Any], out: Path) -> tuple[Path, Path]:
    return write_result(out / "feed_force.json", result), plot_feed_force(result, out / "feed_force.png")
