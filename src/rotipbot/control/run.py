"""One episode on a cell from its file: every device connected behind the safety supervisor,
the shipped perception, every stream logged, the cell left safe however the episode ends."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from rotipbot.control.episode import Episode, OperatorStop
from rotipbot.hardware.cell import CellFile, CellFileError, build_devices, connected_rig
from rotipbot.hardware.interfaces import Clock, Device
from rotipbot.hardware.mcap_log import LoggingClock, McapLog, RigLogger
from rotipbot.perception.pipeline import LearnedPerception, TactilePerception


def run_on_cell(
    cell: CellFile,
    target: int,
    sheet_thickness: float,
    stand_ins: dict[str, Device] | None = None,
    clock: Clock | None = None,
    log_path: Path | None = None,
    on_event: Callable[[dict[str, Any]], None] | None = None,
    perception: TactilePerception | None = None,
) -> tuple[dict[str, Any], bool]:
    """The episode's result, and whether the operator stopped it (Ctrl-C). ``stand_ins``
    replace the cell's devices by name (a dry run's simulated arm, wrist and gripper, on
    its ``clock``); ``log_path``: an MCAP file of every stream and event."""
    if not cell.look_poses:
        raise CellFileError(
            f"{cell.path}: name look_poses, the poses from which the wrist camera looks for the marker"
        )
    devices = {**build_devices(cell, clock).devices, **(stand_ins or {})}
    perception = perception if perception is not None else LearnedPerception()
    log = McapLog(log_path) if log_path is not None else None

    def event(e: dict[str, Any]) -> None:
        if log is not None:
            log.event(e["t"], e)
        if on_event is not None:
            on_event(e)

    try:
        with connected_rig(cell, devices, clock) as rig:
            if log is not None:
                rig.clock = LoggingClock(rig.clock, RigLogger(log, rig))
            ep = Episode(rig, perception, target=target, on_event=event)
            try:
                return ep.run(list(cell.look_poses), sheet_thickness), False
            except OperatorStop as stop:
                return stop.result, True
    finally:
        if log is not None:
            log.close()
