"""What a badly placed grasp does to a whole sheet (the 3-D shell of `rotipbot.sim.sheet3d`).

Algorithm 1 exists because a vision-only approach meets the stack at a wrong angle: one tip
presses harder than the other, or the tips' line is turned off the corner's bisector. On the
cell's strips those errors cannot skew or slide a sheet sideways (the strip has no lateral
freedom). Here the corner squeeze runs on the 3-D sheet as aligned and with each error, and
the sheet's motion is measured: how far it buckles up between the tips (the feed), how much
it turns and shifts as a whole (vertices away from both tips, a rigid fit), and how far it
slides under the passive tip.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rotipbot.experiments.figures import pyplot, save_figure
from rotipbot.experiments.provenance import write_result
from rotipbot.sim.sheet3d import SheetSqueeze, SheetSqueezeConfig, planar_motion

CASES: dict[str, dict[str, float]] = {
    "aligned": {},
    "passive tip at 1 N": {"passive_force": 1.0},
    "tips' line 20 deg off the bisector": {"yaw_error_deg": 20.0},
}


@dataclass(frozen=True)
class SheetSlipConfig:
    cases: tuple[str, ...] = tuple(CASES)
    location: str = "corner"
    squeeze_speed: float = 2.0  # rad/s, the squeeze study's
    squeeze_time: float = 1.0
    fine: float = 0.006  # m, mesh at the tips
    far: float = 0.08  # m: vertices at least this far from both tips move as the rigid sheet


def sheet_slip(cfg: SheetSlipConfig, case: str) -> dict[str, Any]:
    scene = SheetSqueeze(SheetSqueezeConfig(location=cfg.location, fine=cfg.fine, **CASES[case]))
    scene.press()
    before = scene.vertices()
    tips = np.stack([scene.p_active, scene.p_passive])
    gap = np.linalg.norm(before[:, None, :2] - tips[None], axis=2)
    passive = int(np.argmin(gap[:, 1]))
    forces: list[float] = []
    scene.squeeze(
        cfg.squeeze_speed, cfg.squeeze_time, lambda t, f, top: forces.append(float(-(f[:2] @ scene.u)))
    )
    after = scene.vertices()
    far = gap.min(axis=1) >= cfg.far
    yaw, shift = planar_motion(before[far], after[far])
    along = (before[:, :2] - scene.p_active) @ scene.u
    across = (before[:, :2] - scene.p_active) @ np.array([-scene.u[1], scene.u[0]])
    between = (along > 0) & (along < float(np.linalg.norm(tips[1] - tips[0]))) & (np.abs(across) < 0.02)
    return {
        "buckle_mm": 1000 * float(after[between, 2].max() - scene.cfg.contact_radius),
        "sheet_yaw_deg": yaw,
        "sheet_shift_along_mm": 1000 * float(shift @ scene.u),
        "sheet_shift_across_mm": 1000 * float(shift @ np.array([-scene.u[1], scene.u[0]])),
        "passive_slip_mm": 1000 * float(np.linalg.norm(after[passive, :2] - before[passive, :2])),
        "mean_force_n": float(np.mean(forces[len(forces) // 5 :])),
        "tips_m": tips.tolist(),
        "rest_m": scene.rest[:, :2].tolist(),
        "before_m": before[:, :2].tolist(),
        "after_m": after.tolist(),
        "size_m": scene.cfg.sheet_size,
    }


def run_sheet_slip(
    cfg: SheetSlipConfig = SheetSlipConfig(),
    progress: Callable[[Iterable[Any]], Iterable[Any]] = lambda x: x,
) -> dict[str, Any]:
    cases = {case: sheet_slip(cfg, case) for case in progress(list(cfg.cases))}
    return {"cases": cases, "config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}}


def _outline(xy: np.ndarray, rest: np.ndarray, size: float) -> list[np.ndarray]:
    """The four edges of the sheet, each as its vertices in order (``rest``: the flat mesh)."""
    edges = []
    for axis, value in ((1, 0.0), (0, size), (1, size), (0, 0.0)):
        on = np.isclose(rest[:, axis], value, atol=1e-7)
        edges.append(xy[on][np.argsort(rest[on, 1 - axis])])
    return edges


def plot_sheet_slip(result: dict[str, Any], path: Path) -> Path:
    plt = pyplot()
    cases = result["cases"]
    fig, axes = plt.subplots(1, len(cases), figsize=(4.2 * len(cases), 4.4), squeeze=False)
    for ax, (name, r) in zip(axes[0], cases.items(), strict=True):
        rest, before, after = (np.array(r[k]) for k in ("rest_m", "before_m", "after_m"))
        for e in _outline(before, rest, r["size_m"]):
            ax.plot(1000 * e[:, 0], 1000 * e[:, 1], color="0.7", lw=1)
        for e in _outline(after[:, :2], rest, r["size_m"]):
            ax.plot(1000 * e[:, 0], 1000 * e[:, 1], color="tab:blue", lw=1.2)
        up = after[:, 2] > 0.002
        ax.scatter(1000 * after[up, 0], 1000 * after[up, 1], s=3, c="tab:orange", label="lifted > 2 mm")
        for (x, y), label in zip(r["tips_m"], ("active", "passive"), strict=True):
            ax.add_patch(plt.Circle((1000 * x, 1000 * y), 12, fill=False, color="k"))
            ax.annotate(label, (1000 * x, 1000 * y), fontsize=7, ha="center")
        ax.set(
            xlim=(-20, 160),
            ylim=(-20, 160),
            aspect="equal",
            xlabel="mm",
            title=f"{name}\nturned {r['sheet_yaw_deg']:.2f} deg, buckled {r['buckle_mm']:.0f} mm",
        )
        ax.title.set_fontsize(8)
    axes[0][0].legend(fontsize=7, loc="upper right")
    return save_figure(fig, path, dpi=110)


def write_sheet_slip(result: dict[str, Any], out: Path) -> tuple[Path, Path]:
    return write_result(out / "sheet-slip.json", result), plot_sheet_slip(result, out / "sheet-slip.png")
