"""`rotipbot robot`: a real cell."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from rotipbot.cli.common import (
    _run,
    _table,
    console,
    robot_app,
)


@robot_app.command("check")
def robot_check(
    cell: Annotated[
        Path,
        typer.Option(
            "--cell", help="Cell file (JSON): each device's driver and settings; see rotipbot.hardware.cell."
        ),
    ],
) -> None:
    """Connect to each device of a cell, read it once, release it, and say what works."""
    from rotipbot.hardware.cell import check_cell, load_cell

    rows = _run(check_cell, _run(load_cell, cell))
    table = _table(f"Cell {cell}", "device", "status", "detail")
    for r in rows:
        colour = {"ok": "green", "missing": "yellow"}.get(r["status"], "red")
        table.add_row(r["device"], f"[{colour}]{r['status']}[/]", escape(r["detail"]))
    console.print(table)
    if any(r["status"] != "ok" for r in rows):
        raise typer.Exit(code=1)
