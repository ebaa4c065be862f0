"""`rotipbot sim`: watch the simulated cell."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from rotipbot.cli.common import (
    _run,
    console,
    sim_app,
)


@sim_app.command("record")
def sim_record(
    out: Annotated[Path, typer.Option("--out", "-o", help="Video file (.mp4 or .gif).")] = Path(
        "results/press-and-roll.gif"
    ),
    material: str = "printer",
    sheets: int = 5,
    roll_time: float = 4.0,
    tip: Annotated[str, typer.Option(help="rotip | rigid | tacrot")] = "rotip",
    camera: Annotated[str, typer.Option(help="side | wrist_rgbd")] = "side",
    seed: int = 0,
) -> None:
    """Record a scripted press-and-roll of the active tip."""
    from rotipbot.sim.cell import CellConfig, TipSpec
    from rotipbot.sim.record import record_press_and_roll

    info = _run(
        lambda: record_press_and_roll(
            CellConfig(material=material, n_sheets=sheets, tip=TipSpec(variant=tip), seed=seed),
            out,
            roll_time,
            camera,
        )
    )
    console.print(
        f"wrote {out}: {info['frames']} frames; top sheet's corner moved {info['top_edge_travel_mm']:.1f} mm, {info['sheets_fed']} sheets fed"
    )


@sim_app.command("tactile-strip")
def sim_tactile_strip(
    out: Annotated[Path, typer.Option("--out", "-o", help="PNG to write.")] = Path(
        "results/tactile_before_after.png"
    ),
    material: str = "printer",
    sheets: int = 6,
    seed: int = 0,
) -> None:
    """The active tip's image while feeding: rigid segments on a 4-px grid (top) vs the smooth sheet surface the sensor renders (bottom)."""
    from rotipbot.sim.cell import CellConfig
    from rotipbot.sim.record import tactile_before_after

    info = _run(lambda: tactile_before_after(CellConfig(material=material, n_sheets=sheets, seed=seed), out))
    console.print(f"wrote {out}: {info['frames']} moments")
