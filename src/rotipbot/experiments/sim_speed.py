"""How fast the simulated cell runs, and whether the reduced stack changes the physics.

Real-time factor = simulated seconds / wall seconds while the active tip feeds; the
fidelity check runs one scenario with the reduced stack (two deformable sheets on a
rigid block) and with every sheet deformable, over several stack placements (seeds), and
compares what moved and the mean feed and forces: one placement's outcome is chaotic
(rounding-level changes to the arm's servo moved the bottom sheet 0.13 or 0.86 mm).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rotipbot.experiments.figures import pyplot, save_figure
from rotipbot.experiments.provenance import host, write_result
from rotipbot.sim.cell import CellConfig
from rotipbot.sim.scenarios import PressRoll, SimRig, press, roll


@dataclass(frozen=True)
class SimSpeedConfig:
    stack_sizes: tuple[int, ...] = (1, 5, 10, 15)
    roll_time: float = 2.0
    episode_sheets: int = 10
    episode_roll_time: float = 20.0  # at most; the episode ends when every sheet is fed
    fidelity_material: str = "coated"
    fidelity_sheets: int = 3
    fidelity_roll_time: float = 3.0
    fidelity_stand_friction: float = 0.4  # a rubber mat: where the reduction's fixed lower stack is valid
    fidelity_seeds: int = 5
    moved_threshold: float = 5e-4  # m of edge travel that counts as "moved"
    seed: int = 0


def _feed(cfg: CellConfig, roll_time: float, target: int | None = None) -> dict[str, Any]:
    """Press, then roll; wall time and outcome of the rolling phase."""
    rig = SimRig.create(cfg)
    try:
        t0 = time.perf_counter()
        press(rig)
        t_press = time.perf_counter() - t0
        cell = rig.cell
        R_S_W = cell.T_S_W[:3, :3]
        edges0 = np.array([cell.edge_x(i) for i in range(cfg.n_sheets)])
        forces: list[np.ndarray] = []
        t1, s1 = time.perf_counter(), cell.time
        fed_at: list[float] = []

        def record(r: SimRig) -> None:
            forces.append(
                np.concatenate(
                    [R_S_W @ r.cell.tip_contact_force("active"), R_S_W @ r.cell.tip_contact_force("passive")]
                )
            )
            fed_at.extend([r.cell.time - s1] * (len(r.cell.fed) - len(fed_at)))

        roll(
            rig,
            PressRoll(roll_time=roll_time),
            on_step=record,
            until=None if target is None else lambda r: len(r.cell.fed) >= target,
        )
        wall = time.perf_counter() - t1
        moved = np.array([cell.edge_x(i) for i in range(cfg.n_sheets)]) - edges0
        f = np.array(forces)
        return {
            "sim_s": cell.time - s1,
            "wall_s": wall,
            "press_wall_s": t_press,
            "real_time_factor": (cell.time - s1) / wall,
            "edge_travel_mm": (moved * 1e3).tolist(),
            "sheets_fed": cell.sheets_between_fingers(),
            "fed_at_s": fed_at,
            "active_normal_n": float(f[:, 2].mean()),
            "active_tangential_n": float(np.abs(f[:, 0]).mean()),
            "passive_normal_n": float(f[:, 5].mean()),
        }
    finally:
        rig.close()


def _rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-9)


def run_sim_speed(
    cfg: SimSpeedConfig = SimSpeedConfig(), progress: Callable[[Iterable[Any]], Iterable[Any]] = lambda x: x
) -> dict[str, Any]:
    n_fid = cfg.fidelity_sheets
    seeds = [cfg.seed + k for k in range(cfg.fidelity_seeds)]
    jobs = (
        [("speed", n) for n in cfg.stack_sizes]
        + [("episode", cfg.episode_sheets)]
        + [(kind, k) for k in seeds for kind in ("reduced", "full")]
    )
    out: dict[str, Any] = {"host": host(), "real_time_factor": {}, "runs": {}}
    for kind, n in progress(jobs):
        key = f"{kind}-{n}"
        if kind == "speed":
            r = _feed(CellConfig(n_sheets=n, seed=cfg.seed), cfg.roll_time)
            out["real_time_factor"][str(n)] = r["real_time_factor"]
        elif kind == "episode":
            t0 = time.perf_counter()
            r = _feed(CellConfig(n_sheets=n, seed=cfg.seed), cfg.episode_roll_time, target=n)
            out["episode_wall_s"] = time.perf_counter() - t0
            out["episode_sheets_fed"] = r["sheets_fed"]
            out["episode_sim_s"] = r["sim_s"]
            out["episode_feed_times_s"] = np.diff([0.0, *r["fed_at_s"]]).tolist()
        else:
            deformable = 2 if kind == "reduced" else None
            cell_cfg = CellConfig(
                n_sheets=n_fid,
                material=cfg.fidelity_material,
                deformable=deformable,
                stand_friction=cfg.fidelity_stand_friction,
                seed=n,
            )
            r = _feed(cell_cfg, cfg.fidelity_roll_time)
            key = f"{kind}-{n_fid}-seed{n}"
        out["runs"][key] = r
    out["fidelity"] = _fidelity(
        cfg,
        [out["runs"][f"reduced-{n_fid}-seed{k}"] for k in seeds],
        [out["runs"][f"full-{n_fid}-seed{k}"] for k in seeds],
    )
    out["config"] = {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}
    out["targets"] = {"episode_wall_s_max": 60.0}
    return out


FORCES = ("active_normal_n", "active_tangential_n", "passive_normal_n")


def _fidelity(cfg: SimSpeedConfig, red: list[dict[str, Any]], full: list[dict[str, Any]]) -> dict[str, Any]:
    """Reduced against full over the same placements: means of the feed and the forces
    within 20 %; which sheets move is reported per placement."""
    moved = lambda r: [i for i, d in enumerate(r["edge_travel_mm"]) if abs(d) > cfg.moved_threshold * 1e3]
    feed_r, feed_f = ([r["edge_travel_mm"][cfg.fidelity_sheets - 1] for r in runs] for runs in (red, full))
    mean = lambda runs, k: float(np.mean([r[k] for r in runs]))
    fid = {
        "scenario": f"{cfg.fidelity_sheets} {cfg.fidelity_material} sheets on a stand with friction "
        f"{cfg.fidelity_stand_friction}, press 4 N, roll {cfg.fidelity_roll_time} s at 90 deg/s, {len(red)} placements",
        "moved_sheets_reduced": [moved(r) for r in red],
        "moved_sheets_full": [moved(r) for r in full],
        "same_sheets_move": sum(moved(a) == moved(b) for a, b in zip(red, full)),
        "placements": len(red),
        "feed_mm_reduced": float(np.mean(feed_r)),
        "feed_mm_full": float(np.mean(feed_f)),
        "feed_mm_std_reduced": float(np.std(feed_r)),
        "feed_mm_std_full": float(np.std(feed_f)),
        "feed_rel_diff": _rel(float(np.mean(feed_r)), float(np.mean(feed_f))),
        "force_rel_diff": {k: _rel(mean(red, k), mean(full, k)) for k in FORCES},
        "forces_reduced": {k: mean(red, k) for k in FORCES},
        "forces_full": {k: mean(full, k) for k in FORCES},
    }
    fid["within_20_percent"] = bool(
        fid["feed_rel_diff"] <= 0.2 and max(fid["force_rel_diff"].values()) <= 0.2
    )
    return fid


def plot_sim_speed(result: dict[str, Any], path: Path) -> Path:
    plt = pyplot()
    fig, (a0, a2, a1) = plt.subplots(1, 3, figsize=(15, 4))
    ns = list(result["real_time_factor"])
    a0.bar(ns, [result["real_time_factor"][n] for n in ns], color="tab:blue")
    a0.axhline(1.0, color="k", ls=":", lw=1)
    a0.set(
        xlabel="sheets in the stack",
        ylabel="real-time factor",
        title="Simulation speed while feeding (2 cores)",
    )
    labels = ["feed (mm)", "active N (N)", "active T (N)", "passive N (N)"]
    fid = result["fidelity"]
    vals_r = [fid["feed_mm_reduced"], *fid["forces_reduced"].values()]
    vals_f = [fid["feed_mm_full"], *fid["forces_full"].values()]
    x = np.arange(len(labels))
    a1.bar(x - 0.2, vals_r, 0.4, label="reduced (2 deformable + block)")
    a1.bar(x + 0.2, vals_f, 0.4, label="every sheet deformable")
    a1.set_xticks(x, labels)
    a1.set(
        title=f"Fidelity, {result['config']['fidelity_sheets']} sheets, mean of {fid['placements']} placements"
    )
    times = result.get("episode_feed_times_s", [])
    a2.bar(np.arange(1, len(times) + 1), times, color="tab:green")
    a2.set(
        xlabel="sheet",
        ylabel="feed time (s)",
        title=f"{len(times)}-sheet episode: {result['episode_wall_s']:.0f} s wall",
    )
    a1.legend(fontsize=8)
    return save_figure(fig, path, dpi=110)


def write_sim_speed(result: dict[str, Any], out: Path) -> tuple[Path, Path]:
    return write_result(out / "sim-speed.json", result), plot_sim_speed(result, out / "sim-speed.png")
