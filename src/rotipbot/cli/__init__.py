"""The `rotipbot` command line: thin commands (parse, call one function of the package, print)."""

from __future__ import annotations

import typer

# importing each module registers its commands on the groups of `common`
from rotipbot.cli import bench_sim, bench_system, bench_tactile, calibrate, data, robot, sim, train  # noqa: F401
from rotipbot.cli.common import bench, calibrate_app, data_app, robot_app, sensor, sim_app, train_app
from rotipbot.cli.demo import demo

app = typer.Typer(
    help="RoTipBot: thin, flexible object handling with rotatable tactile fingertips.", no_args_is_help=True
)
app.command("demo")(demo)
app.add_typer(bench, name="bench")
app.add_typer(calibrate_app, name="calibrate")
app.add_typer(sensor, name="sensor")
app.add_typer(sim_app, name="sim")
app.add_typer(data_app, name="data")
app.add_typer(train_app, name="train")
app.add_typer(robot_app, name="robot")

__all__ = [
    "app",
    "bench_sim",
    "bench_system",
    "bench_tactile",
    "calibrate",
    "data",
    "main",
    "robot",
    "sim",
    "train",
]


def main() -> None:  # pragma: no cover
    app()
