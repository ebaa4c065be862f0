"""Where to squeeze a sheet (paper Sec. V-A, Appendix B/C, Figs. 7-8), in the simulated cell.

Force study: both tips press one 30 x 30 cm printer sheet (4 N each by default), then the active tip
turns at 2 rad/s for 1 s (Appendix B's load) and the tangential force the sheet exerts on
it is recorded (peak of its 50 ms running mean after spin-up), at the centre, an edge, a
corner along the edge (case 1) and a corner along its bisector (case 2). The sheet is the
cell's strip (``sheet="strip"``) or a whole 3-D shell (``sheet="3d"``, `rotipbot.sim.sheet3d`),
which then also reports the strip's forces beside its own: the strip's w(x) checked against
a sheet that bends where it will. Feeding study (Fig. 8): a 10-sheet stack of strips, the
active tip turning at 90 deg/s for 5 s; how many sheets were fed between the fingers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rotipbot.exceptions import InvalidInputError
from rotipbot.experiments.figures import pyplot, save_figure
from rotipbot.experiments.paper import PAPER_MAX_FORCE_N
from rotipbot.experiments.provenance import write_result
from rotipbot.materials import get_material
from rotipbot.sim.cell import HALF_SPACING, CellConfig
from rotipbot.sim.scenarios import PressRoll, SimRig, press, roll
from rotipbot.sim.sheet3d import SheetSqueeze, SheetSqueezeConfig

SHEET_MODELS = ("strip", "3d")

LABELS = {
    "centre": "centre",
    "edge": "edge",
    "corner_edge": "corner, case 1 (along the edge)",
    "corner": "corner, case 2 (bisector)",
}


@dataclass(frozen=True)
class SqueezeConfig:
    locations: tuple[str, ...] = ("centre", "edge", "corner_edge", "corner")
    sheet_halfwidth: float = 0.15  # a 30 cm sheet (Appendix C)
    squeeze_speed: float = 2.0  # rad/s (Appendix B)
    squeeze_time: float = 1.0
    normal_force: float = 4.0  # N per tip in the force study (the cell's press; the paper gives none)
    spin_up: float = 0.15  # s excluded from the peak (see squeeze_force)
    feed_sheets: int = 10
    feed_speed: float = math.radians(90.0)
    feed_time: float = 5.0
    material: str = "printer"
    seed: int = 0
    mass_scale: float = 1e4  # the cell's: its inertia in the 1 s squeeze is part of the force
    sheet: str = "strip"  # the force study's sheet: the cell's strip or a 3-D shell
    fine: float = 0.004  # m, the 3-D mesh's spacing around the tips

    def __post_init__(self) -> None:
        if not (math.isfinite(self.normal_force) and 0.0 < self.normal_force <= 20.0):
            raise InvalidInputError(f"normal_force must be in (0, 20] N, got {self.normal_force}")
        if self.sheet not in SHEET_MODELS:
            raise InvalidInputError(f"unknown sheet model '{self.sheet}' (known: {', '.join(SHEET_MODELS)})")


def _cell(cfg: SqueezeConfig, location: str, n_sheets: int) -> tuple[CellConfig, float]:
    length = 0.3 if location == "centre" else 0.15
    offset = length / 2 - HALF_SPACING if location == "centre" else 0.015
    return CellConfig(
        material=cfg.material,
        n_sheets=n_sheets,
        location=location,
        strip_length=length,
        bending_halfwidth=cfg.sheet_halfwidth,
        mass_scale=cfg.mass_scale,
        seed=cfg.seed,
    ), offset


def _steady(cfg: SqueezeConfig, t: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Once the tip is up to speed: the start-up jerk accelerates the (mass-scaled) sheet and
    is not the squeezing force."""
    return (t > cfg.spin_up) & (t < t[-1] - 0.03)


def _summary(cfg: SqueezeConfig, trace: list[tuple[float, float]], **extra: Any) -> dict[str, Any]:
    t = np.array([v for v, _ in trace])
    f = np.array([v for _, v in trace])
    # the peak of the 50 ms running mean
    steady = np.convolve(f, np.ones(5) / 5, mode="same")[_steady(cfg, t)]
    return {
        "max_force_n": float(steady.max()),
        "mean_force_n": float(steady.mean()),
        "time_s": t.tolist(),
        "force_n": f.tolist(),
        **extra,
    }


def squeeze_force(cfg: SqueezeConfig, location: str) -> dict[str, Any]:
    return (_sheet_force if cfg.sheet == "3d" else _strip_force)(cfg, location)


def _sheet_force(cfg: SqueezeConfig, location: str) -> dict[str, Any]:
    scene = SheetSqueeze(
        SheetSqueezeConfig(
            location=location, material=cfg.material, fine=cfg.fine, normal_force=cfg.normal_force
        )
    )
    scene.press()
    trace: list[tuple[float, float]] = []
    normal: list[float] = []
    heights: list[float] = []

    def sample(t: float, force: NDArray[np.float64], top: float) -> None:
        trace.append((t, float(abs(force[:2] @ scene.u))))
        normal.append(float(force[2]))
        heights.append(top)

    scene.squeeze(cfg.squeeze_speed, cfg.squeeze_time, sample)
    # Appendix C's F_f2: what dragging the sheet under the pressed tip over the table costs
    # wherever the tip presses; the rest of the force depends on the location
    table = (
        get_material(cfg.material).mu_table * np.array(normal)[_steady(cfg, np.array([t for t, _ in trace]))]
    )
    return _summary(
        cfg,
        trace,
        table_friction_n=float(table.mean()),
        contact_height_m=heights,
        vertices=scene.n_vertices,
    )


def _strip_force(cfg: SqueezeConfig, location: str) -> dict[str, Any]:
    cell_cfg, offset = _cell(cfg, location, 1)
    rig = SimRig.create(cell_cfg)
    try:
        p = PressRoll(
            active_offset=offset,
            roll_time=cfg.squeeze_time,
            roll_speed=cfg.squeeze_speed,
            normal_force=cfg.normal_force,
        )
        press(rig, p)
        R = rig.cell.T_S_W[:3, :3]
        t0 = rig.cell.time
        trace: list[tuple[float, float]] = []
        roll(
            rig,
            p,
            on_step=lambda r: trace.append(
                (r.cell.time - t0, float(abs((R @ r.cell.tip_contact_force("active"))[0])))
            ),
        )
        return _summary(cfg, trace)
    finally:
        rig.close()


def sheets_fed(cfg: SqueezeConfig, location: str) -> int:
    cell_cfg, offset = _cell(cfg, location, cfg.feed_sheets)
    rig = SimRig.create(cell_cfg)
    try:
        p = PressRoll(active_offset=offset, roll_time=cfg.feed_time, roll_speed=cfg.feed_speed)
        press(rig, p)
        roll(rig, p)
        return rig.cell.sheets_between_fingers()
    finally:
        rig.close()


def run_squeeze(
    cfg: SqueezeConfig = SqueezeConfig(), progress: Callable[[Iterable[Any]], Iterable[Any]] = lambda x: x
) -> dict[str, Any]:
    """The force study on ``cfg.sheet`` (with the strip's beside a 3-D sheet's) and the
    feeding study on strips."""
    jobs = [("force", loc) for loc in cfg.locations]
    if cfg.sheet == "3d":
        jobs += [("strip", loc) for loc in cfg.locations]
    jobs += [("feed", loc) for loc in cfg.locations]
    forces, strip, fed = {}, {}, {}
    for kind, loc in progress(jobs):
        if kind == "force":
            forces[loc] = squeeze_force(cfg, loc)
        elif kind == "strip":
            strip[loc] = squeeze_force(replace(cfg, sheet="strip"), loc)
        else:
            fed[loc] = sheets_fed(cfg, loc)
    paper_order = sorted(cfg.locations, key=lambda loc: -PAPER_MAX_FORCE_N[loc])
    order = {
        k: sorted(cfg.locations, key=lambda loc: -forces[loc][k]) for k in ("max_force_n", "mean_force_n")
    }
    fidelity = (
        {
            "strip_max_force_n": {loc: strip[loc]["max_force_n"] for loc in cfg.locations},
            "strip_mean_force_n": {loc: strip[loc]["mean_force_n"] for loc in cfg.locations},
            "table_friction_n": {loc: forces[loc]["table_friction_n"] for loc in cfg.locations},
        }
        if strip
        else {}
    )
    return {
        "sheet": cfg.sheet,
        "max_force_n": {loc: forces[loc]["max_force_n"] for loc in cfg.locations},
        "mean_force_n": {loc: forces[loc]["mean_force_n"] for loc in cfg.locations},
        **fidelity,
        "paper_max_force_n": {loc: PAPER_MAX_FORCE_N[loc] for loc in cfg.locations},
        "paper_force_order": paper_order,
        "force_order": order["max_force_n"],
        "mean_force_order": order["mean_force_n"],
        "ordering_reproduced": order["max_force_n"] == paper_order,
        "mean_ordering_reproduced": order["mean_force_n"] == paper_order,
        "sheets_fed": fed,
        "traces": {
            loc: {
                k: v
                for k, v in forces[loc].items()
                if k not in ("max_force_n", "mean_force_n", "table_friction_n")
            }
            for loc in cfg.locations
        },
        "config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__},
    }


def plot_squeeze(result: dict[str, Any], path: Path) -> Path:
    plt = pyplot()
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(11, 4))
    for loc, tr in result["traces"].items():
        smooth = np.convolve(tr["force_n"], np.ones(5) / 5, mode="same")
        a0.plot(tr["time_s"], smooth, label=f"{LABELS[loc]} (paper max {PAPER_MAX_FORCE_N[loc]} N)")
    a0.set(
        xlabel="time since the squeeze began (s)",
        ylabel="force on the active tip (N), 50 ms mean",
        title=f"Squeezing one sheet (sim, {'3-D shell' if result.get('sheet') == '3d' else 'strip'})",
    )
    a0.legend(fontsize=7)
    locs = list(result["sheets_fed"])
    a1.bar(
        [LABELS[loc].split(" (")[0] for loc in locs],
        [result["sheets_fed"][loc] for loc in locs],
        color="tab:green",
    )
    a1.set(ylabel="sheets fed in 5 s at 90 deg/s", title="Grasp location trial (Fig. 8)")
    return save_figure(fig, path, dpi=110)


def write_squeeze(result: dict[str, Any], out: Path) -> tuple[Path, Path]:
    return write_result(out / "squeeze.json", result), plot_squeeze(result, out / "squeeze.png")
