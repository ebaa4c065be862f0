"""`rotipbot bench` for the simulator itself: its speed and the squeeze forces (Fig. 7)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from rotipbot.cli.common import (
    EdgesOpt,
    OutDir,
    _progress,
    _run,
    _table,
    bench,
    console,
    on_host,
)


@bench.command("perception-cost")
def bench_perception_cost(
    out: OutDir = Path("results/perception-cost"),
    frames: Annotated[int, typer.Option(min=3, help="Pairs of frames to time.")] = 60,
    material: str = "printer",
    edges: EdgesOpt = None,
) -> None:
    """Milliseconds per pair of frames of each learned-perception stage while feeding, in the
    simulator's loop and on a 30 Hz stream of the same frames (what a real sensor gives)."""
    from rotipbot.experiments.perception_cost import perception_cost, write_perception_cost

    cost = _run(
        perception_cost, frames=frames, material=material, edges=None if edges is None else str(edges)
    )
    table = _table("Learned perception per pair of frames (ms)", "stage", "in the loop", "30 Hz stream")
    for stage, ms in cost["median_ms"].items():
        table.add_row(
            stage, f"{ms:.1f}", f"{cost['stream_ms'][stage]:.1f}" if stage in cost["stream_ms"] else "-"
        )
    table.add_row(
        "learned perception, one after the other",
        f"{cost['sequential_ms']:.1f}",
        f"{cost['stream_sequential_ms']:.1f}",
    )
    table.add_row(
        "learned perception, both tips side by side (the episode's way)",
        f"{cost['perception_ms']:.1f}",
        f"{cost['stream_perception_ms']:.1f}",
    )
    console.print(table)
    console.print(on_host(cost["host"]))
    console.print(
        f"budget at 30 Hz: {cost['budget_ms']:.1f} ms; wrote {', '.join(map(str, write_perception_cost(cost, out)))}"
    )


@bench.command("sim-speed")
def bench_sim_speed(
    out: OutDir = Path("results/sim-speed"),
    seed: Annotated[int, typer.Option(help="Seed of the stack placement.")] = 0,
) -> None:
    """Real-time factor for 1/5/10/15-sheet stacks, a 10-sheet episode, reduced-vs-full fidelity."""
    from rotipbot.experiments.sim_speed import (
        SimSpeedConfig,
        run_sim_speed,
        write_sim_speed,
    )

    result = _run(run_sim_speed, SimSpeedConfig(seed=seed), progress=_progress("simulating"))
    json_path, png_path = write_sim_speed(result, out)
    table = _table("Simulation speed while feeding", "sheets", "real-time factor")
    for n, rtf in result["real_time_factor"].items():
        table.add_row(n, f"{rtf:.2f}")
    console.print(table)
    fid = result["fidelity"]
    times = result["episode_feed_times_s"]
    console.print(
        f"10-sheet feeding episode: {result['episode_sheets_fed']} sheets fed in {result['episode_sim_s']:.1f} s of rolling "
        f"({np.mean(times) if times else float('nan'):.2f} s per sheet), {result['episode_wall_s']:.1f} s wall (target <= 60 s)"
    )
    console.print(
        f"fidelity ({fid['scenario']}): the same sheets move in {fid['same_sheets_move']} of {fid['placements']}, "
        f"feed {fid['feed_mm_reduced']:.2f} +- {fid['feed_mm_std_reduced']:.2f} vs "
        f"{fid['feed_mm_full']:.2f} +- {fid['feed_mm_std_full']:.2f} mm, mean forces within "
        f"{100 * max(fid['force_rel_diff'].values()):.0f} % -> {'PASS' if fid['within_20_percent'] else 'FAIL'} (20 % criterion)"
    )
    console.print(on_host(result["host"]))
    console.print(f"wrote {json_path} and {png_path}")


@bench.command("squeeze")
def bench_squeeze(
    out: OutDir = Path("results/squeeze"),
    seed: Annotated[int, typer.Option(help="Seed of the stack placement.")] = 0,
    mass_scale: Annotated[
        float, typer.Option(help="The sheets' mass scale (the cell's 1e4; lower is closer to quasi-static).")
    ] = 1e4,
    sheet: Annotated[
        str,
        typer.Option(
            help="The force study's sheet: the cell's strip, or a whole 3-D shell (about 8 min; "
            "the strip's forces are reported beside it)."
        ),
    ] = "strip",
    normal_force: Annotated[
        float, typer.Option(min=0.1, max=20.0, help="Each tip's press in the force study (N).")
    ] = 4.0,
    fine: Annotated[
        float, typer.Option(min=0.002, help="The 3-D mesh's spacing around the tips (m).")
    ] = 0.004,
) -> None:
    """Squeezing force by location and sheets fed in 5 s (paper Figs. 7-8, Appendix C)."""
    from rotipbot.experiments.squeeze import (
        LABELS,
        SqueezeConfig,
        run_squeeze,
        write_squeeze,
    )

    cfg = _run(
        SqueezeConfig, seed=seed, mass_scale=mass_scale, sheet=sheet, fine=fine, normal_force=normal_force
    )
    result = _run(run_squeeze, cfg, progress=_progress("squeezing"))
    json_path, png_path = write_squeeze(result, out)
    strip = result.get("strip_mean_force_n")
    table = _table(
        f"Squeezing one sheet ({'3-D shell' if strip else 'strip'}): force on the active tip (N), "
        "and sheets fed in 5 s",
        "location",
        "peak (sim)",
        "mean (sim)",
        *(("table friction", "strip peak", "strip mean") if strip else ()),
        "paper peak",
        "sheets fed",
    )
    for loc in result["max_force_n"]:
        table.add_row(
            LABELS[loc],
            f"{result['max_force_n'][loc]:.3f}",
            f"{result['mean_force_n'][loc]:.3f}",
            *(
                (
                    f"{result['table_friction_n'][loc]:.3f}",
                    f"{result['strip_max_force_n'][loc]:.3f}",
                    f"{strip[loc]:.3f}",
                )
                if strip
                else ()
            ),
            f"{result['paper_max_force_n'][loc]:.3f}",
            str(result["sheets_fed"][loc]),
        )
    console.print(table)
    console.print(
        f"paper ordering {' > '.join(result['paper_force_order'])}: peak "
        f"{'reproduced' if result['ordering_reproduced'] else 'NOT reproduced'}, "
        f"mean {'reproduced' if result['mean_ordering_reproduced'] else 'NOT reproduced'}"
    )
    console.print(f"wrote {json_path} and {png_path}")


@bench.command("sheet-slip")
def bench_sheet_slip(
    out: OutDir = Path("results/sheet-slip"),
    fine: Annotated[
        float, typer.Option(min=0.002, help="The 3-D mesh's spacing around the tips (m).")
    ] = 0.006,
) -> None:
    """A corner squeeze on the 3-D sheet, aligned and with the errors Algorithm 1 corrects (one
    tip pressing less, the tips' line off the bisector): how the sheet buckles, turns and slides."""
    from rotipbot.experiments.sheet_slip import SheetSlipConfig, run_sheet_slip, write_sheet_slip

    result = _run(run_sheet_slip, SheetSlipConfig(fine=fine), progress=_progress("squeezing"))
    json_path, png_path = write_sheet_slip(result, out)
    table = _table(
        "Corner squeeze on the 3-D sheet, 1 s at 2 rad/s",
        "case",
        "buckle (mm)",
        "sheet turned (deg)",
        "shift along / across (mm)",
        "slid under passive (mm)",
        "force (N)",
    )
    for name, r in result["cases"].items():
        table.add_row(
            name,
            f"{r['buckle_mm']:.1f}",
            f"{r['sheet_yaw_deg']:.2f}",
            f"{r['sheet_shift_along_mm']:.1f} / {r['sheet_shift_across_mm']:.1f}",
            f"{r['passive_slip_mm']:.1f}",
            f"{r['mean_force_n']:.2f}",
        )
    console.print(table)
    console.print(f"wrote {json_path} and {png_path}")


@bench.command("feed-force")
def bench_feed_force(
    out: OutDir = Path("results/feed-force"),
    seed: Annotated[int, typer.Option(help="Seed of the stack placement.")] = 0,
    tip_stiffness: Annotated[
        float | None, typer.Option(help="The tip's elastomer stiffness (N/m); default: the cell's.")
    ] = None,
    tip_damping: Annotated[
        float | None, typer.Option(help="Its damping (N s/m); default: the cell's.")
    ] = None,
) -> None:
    """Seconds per sheet at each normal force, and the active tip's unloading per fed sheet
    without CA: the mechanism behind Table III."""
    from rotipbot.experiments.feed_force import FeedForceConfig, run_feed_force, write_feed_force
    from rotipbot.sim.cell import TipSpec

    given = {"stiffness": tip_stiffness, "damping": tip_damping}
    cfg = FeedForceConfig(seed=seed, tip=TipSpec(**{k: v for k, v in given.items() if v is not None}))
    result = _run(run_feed_force, cfg, progress=_progress("pressing"))
    json_path, png_path = write_feed_force(result, out)
    table = _table(
        "Feeding at a held pose",
        "normal force (N)",
        "sheets fed",
        "s per sheet fed",
        "s since the last one (at the end)",
    )
    for r in result["runs"]:
        s = result["mean_s_per_sheet"][str(r["force_n"])]
        table.add_row(
            f"{r['force_n']:.2f}",
            str(len(r["fed_at_s"])),
            "-" if s is None else f"{s:.2f}",
            f"{r['open_s']:.2f}",
        )
    console.print(table)
    console.print(f"active tip unloads by {result['unloading_n_per_sheet']:.3f} N per sheet fed (pose held)")
    console.print(f"wrote {json_path} and {png_path}")
