"""`rotipbot robot`: a real cell."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from rotipbot.cli.common import (
    OutDir,
    _fail,
    _run,
    _table,
    console,
    robot_app,
)
from rotipbot.exceptions import RotipbotError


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


@robot_app.command("unlock")
def robot_unlock(
    cell: Annotated[Path, typer.Option("--cell", help="Cell file (JSON) naming the arm.")],
) -> None:
    """Release the arm's protective stop, after you have checked the cell: the software never
    does it by itself. An emergency stop needs the teach pendant."""
    from rotipbot.hardware.cell import load_cell
    from rotipbot.hardware.ur import unlock_protective_stop

    c = _run(load_cell, cell)
    arm = c.devices.get("arm")
    if arm is None or arm.get("driver") != "ur5e":
        _fail(ValueError(f"{cell}: names no ur5e arm to unlock"))
    console.print(_run(unlock_protective_stop, str(arm.get("host", ""))))


@robot_app.command("run")
def robot_run(
    cell: Annotated[Path, typer.Option("--cell", help="Cell file (JSON); it must name look_poses.")],
    out: OutDir = Path("results/robot-run"),
    target: Annotated[int, typer.Option(min=1, help="Sheets to grasp.")] = 10,
    material: Annotated[
        str, typer.Option(help="What the stack is (its thickness sets the adjustment).")
    ] = "printer",
    dry_run: Annotated[
        bool,
        typer.Option(
            "--dry-run", help="Sensors live; the arm, wrist and gripper the simulator's, in real time."
        ),
    ] = False,
    log: Annotated[bool, typer.Option(help="Write every stream to run.mcap (Foxglove).")] = True,
) -> None:
    """Run one episode on a real cell, behind the safety supervisor; writes run.json.

    Ctrl-C stops the arm, holds the tips and leaves the gripper holding. Exit code 0: the
    episode ran to the lift; 1: it ended early (run.json says where and why); 130: Ctrl-C."""
    from rotipbot._atomic import write_json
    from rotipbot.control.run import run_on_cell
    from rotipbot.experiments.provenance import environment
    from rotipbot.hardware.cell import load_cell
    from rotipbot.materials import get_material
    from rotipbot.perception.pipeline import LearnedPerception

    c = _run(load_cell, cell)
    thickness = _run(get_material, material).thickness
    perception = _run(LearnedPerception)
    sim, clock, stand_ins = None, None, None
    if dry_run:
        from rotipbot.sim.dry_run import simulated_motion

        sim, clock, stand_ins = _run(simulated_motion, material)

    def show(e: dict) -> None:
        extra = {k: v for k, v in e.items() if k not in ("t", "phase", "what")}
        console.print(f"{e['t']:8.2f}  {e['phase']:<8} {e['what']}  {escape(str(extra)) if extra else ''}")

    try:
        result, stopped = run_on_cell(
            c,
            target,
            thickness,
            stand_ins=stand_ins,
            clock=clock,
            log_path=out / "run.mcap" if log else None,
            on_event=show,
            perception=perception,
        )
    except RotipbotError as exc:
        _fail(exc)
    finally:
        if sim is not None:
            sim.close()
    code = 130 if stopped else 0
    result.update(
        cell=str(cell),
        material=material,
        dry_run=dry_run,
        perception=perception.finder,
        environment=environment(),
    )
    write_json(out / "run.json", result)
    a = result.get("aborted")
    if a:
        console.print(f"[yellow]ended in {a['phase']}:[/] {escape(a['reason'])}")
        code = code or 1
    else:
        console.print(f"[green]counted {result['counted']} sheets, grasped and lifted[/]")
    console.print(f"wrote {out / 'run.json'}" + (f" and {out / 'run.mcap'}" if log else ""))
    raise typer.Exit(code=code)
