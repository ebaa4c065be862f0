"""Shared pieces of the command line: the command groups, option types, error and progress printing."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import track
from rich.table import Table

from rotipbot.exceptions import RotipbotError

bench = typer.Typer(
    help="Reproduce the paper's measurements; each writes JSON and PNG into --out.", no_args_is_help=True
)
calibrate_app = typer.Typer(help="Calibrate a RoTip sensor (paper Appendix D).", no_args_is_help=True)
sensor = typer.Typer(help="Inspect sensor calibrations.", no_args_is_help=True)
sim_app = typer.Typer(help="The simulated cell (MuJoCo).", no_args_is_help=True)
data_app = typer.Typer(help="Write tactile datasets with exact ground truth.", no_args_is_help=True)
train_app = typer.Typer(
    help="Train the learned perception (needs the extra: pip install -e '.\\[train]').", no_args_is_help=True
)
robot_app = typer.Typer(
    help="A real cell (drivers need the extra: pip install -e '.\\[hardware]').", no_args_is_help=True
)
console = Console()

SegmenterOpt = Annotated[
    Path | None,
    typer.Option(
        help="A contact segmenter (.onnx with its card, e.g. models/colour-mixed/segmentation.onnx) for the "
        "learned perception instead of the shipped one.",
        exists=True,
        dir_okay=False,
    ),
]
TimestepOpt = Annotated[
    float | None,
    typer.Option(
        help="The physics step of the simulated episodes (s; default 0.0005, the cell's). At 0.001 the tables of "
        "results versions up to 10 come out again, and a buckled sheet passes through the next more often; "
        "other steps are other results, stored apart.",
    ),
]
EdgesOpt = Annotated[
    Path | None,
    typer.Option(
        help="A sheet-end finder (.onnx: a segmenter with an edge channel or a YOLO11 detector) for the learned "
        "perception instead of the shipped detector.",
        exists=True,
        dir_okay=False,
    ),
]
CalibrationOpt = Annotated[
    str, typer.Option("--calibration", "-c", help="Calibration file, sensor folder, or shipped sensor name.")
]


def _writable(path: Path) -> Path:
    """An output folder that exists and takes files, checked before any work starts."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".rotipbot-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise typer.BadParameter(f"cannot write into {path}: {exc.strerror or exc}") from exc
    return path


OutDir = Annotated[Path, typer.Option("--out", "-o", help="Output directory.", callback=_writable)]


def _fail(exc: Exception) -> None:
    console.print(
        f"[bold red]error:[/] {escape(str(exc))}"
    )  # a message's own brackets (".[train]") are text, not markup
    raise typer.Exit(code=2)


def _run(fn, *args, **kwargs):
    """Call ``fn``, turning the package's own errors into a message and exit code 2."""
    try:
        return fn(*args, **kwargs)
    except RotipbotError as exc:
        _fail(exc)


def _table(title: str, *columns: str) -> Table:
    table = Table(title=title)
    for col in columns:
        table.add_column(col)
    return table


def _progress(description: str):
    return lambda xs: track(xs, description=description, console=console)


BASELINE_RGB = Path(
    "models/baselines/segmentation-rgb.onnx"
)  # the former default: the frame alone, no reference
COLOUR_MIXED = Path(
    "models/colour-mixed/segmentation.onnx"
)  # the shipped model's data and training, its colours mixed: for sensors never rendered
BASELINE_EDGES = Path(
    "models/baselines/edges.onnx"
)  # the former edge finder: YOLO11n boxes in a contact window


Workers = Annotated[
    int,
    typer.Option(
        "--workers",
        "-j",
        help="Episodes run in this many local processes (results are identical); default: one per core.",
    ),
]
DEFAULT_WORKERS = max(1, min(4, os.cpu_count() or 1))
Quick = Annotated[
    bool, typer.Option("--quick", help="Fewer, shorter episodes (the bench all --quick budget).")
]
Stored = Annotated[
    bool,
    typer.Option(
        "--stored",
        help="Run nothing: summarise the episodes already stored in OUT/episodes (a look at a long bench in progress).",
    ),
]
Backend = Annotated[
    str,
    typer.Option(
        "--backend",
        help="local (processes on this machine) or ray (the cluster RAY_ADDRESS names; needs the cluster extra).",
    ),
]


# The commands run the system as a robot would, on its own senses; the Python API's
# EpisodeConfig keeps the oracle as its default, the fast ground truth that tests and
# studies of the strategy alone want.
CLI_PERCEPTION = "learned"

PerceptionOpt = Annotated[
    str | None,
    typer.Option(
        help="Tactile perception in the loop: learned (the shipped models on the rendered images; the "
        "default), oracle (the simulator's ground truth, the upper bound) or learned-contact (learned "
        "contact, oracle edges)."
    ),
]


def _check_perception(name: str | None) -> str:
    from rotipbot.sim.episode import PERCEPTIONS

    if name is None:
        return CLI_PERCEPTION
    if name not in PERCEPTIONS:
        raise typer.BadParameter(f"--perception must be one of {', '.join(PERCEPTIONS)}, got {name!r}")
    return name


def on_host(h: dict[str, Any]) -> str:
    """The machine a timing bench ran on and how fast it was then (``provenance.host``)."""
    return f"on {h['cpu']}, {h['cores']} cores; its reference workload took {h['reference_ms']:.0f} ms"
