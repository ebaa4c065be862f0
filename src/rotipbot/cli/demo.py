"""`rotipbot demo`: one full simulated episode, narrated."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from rotipbot.cli.common import (
    OutDir,
    PerceptionOpt,
    TimestepOpt,
    _check_perception,
    _run,
    console,
)


def demo(
    out: OutDir = Path("results/demo"),
    sheets: Annotated[int, typer.Option(help="Sheets on the stand.")] = 15,
    target: Annotated[
        int,
        typer.Option(
            help="Sheets to count and grasp (at most --sheets; the stack's last is the hardest to count)."
        ),
    ] = 10,
    material: str = "printer",
    tilt: Annotated[float, typer.Option(help="Stand tilt (deg).")] = 0.0,
    seed: int = 0,
    log: Annotated[
        bool,
        typer.Option(
            "--log/--no-log",
            help="Also write every stream and command to DIR/episode.mcap (open in Foxglove; needs the log extra).",
        ),
    ] = False,
    perception: PerceptionOpt = None,
    timestep: TimestepOpt = None,
) -> None:
    """One full simulated episode: vision, tactile adjustment, counted feeding, grasp; video + report."""
    from rotipbot.experiments.demo import run_demo
    from rotipbot.sim.episode import EpisodeConfig

    def show(e: dict) -> None:
        extra = {k: v for k, v in e.items() if k not in ("t", "phase", "what")}
        console.print(
            f"[dim]{e['t']:6.2f} s[/] [bold]{e['phase']:8s}[/] {e['what']} {extra if extra else ''}"
        )

    perception = _check_perception(perception)
    console.print(
        f"episode: {sheets} {material} sheets at {tilt} deg, target {target}, perception {perception} (simulated time; wall time is longer)"
    )
    res = _run(
        lambda: run_demo(
            out,
            EpisodeConfig(
                material=material,
                n_sheets=sheets,
                target=target,
                stand_tilt_deg=tilt,
                seed=seed,
                perception=perception,
                **({} if timestep is None else {"timestep": timestep}),
            ),
            show,
            log,
        )
    )
    status = (
        f"[red]aborted in {res['aborted']['phase']}: {res['aborted']['reason']}[/]"
        if res["aborted"]
        else "[green]completed[/]"
    )
    console.print(
        f"{status}: counted {res['counted']}, grasped {res['grasped']} -> SR "
        f"{res['success_rate']:.2f}, {res['ppm']:.1f} pages/min over {res['robot_time_s']:.1f} s "
        f"robot time ({res['wall_s']:.0f} s wall)"
    )
    console.print(f"wrote {out / 'report.md'}, {', '.join(res['files'].values())}")
