"""A real cell from a file: which driver runs each device, with which settings.

``cell.json`` (format ``rotipbot-cell``, version 1)::

    {"format": "rotipbot-cell", "version": 1,
     "rig_calibration": "rig.json",
     "gripper": {"driver": "robotiq-2f85", "port": "/dev/serial/by-id/usb-FTDI_...", "max_force_n": 40},
     "tip_motors": {"driver": "dynamixel", "port": "/dev/serial/by-id/usb-ROBOTIS_...", "ids": {"active": 1, "passive": 2}},
     "tactile": {"active": {"driver": "rotip-camera", "source": "/dev/v4l/by-id/..."},
                 "passive": {"driver": "rotip-camera", "source": "/dev/v4l/by-id/..."}},
     "arm": {"driver": "ur5e", "host": "192.168.1.10", "max_speed_m_s": 0.1},
     "camera": {"driver": "realsense-d435", "serial": "123456789012"},
     "look_poses": [[0.45, 0.0, 0.35, 3.1416, 0.0, 0.0]],
     "safety": {"max_wrist_force_n": 60, "workspace_min": [-0.2, -0.6, 0.0]}}

``look_poses``: end-effector poses (UR notation: metres and an axis-angle vector) from which
the wrist camera looks for the stack's marker; ``safety``: the supervisor's limits
(:class:`~rotipbot.hardware.safety.SafetyLimits`, its defaults where not given). Paths are
relative to the file. Drivers are imported only when a cell uses them, so a
missing vendor library is a message naming the extra to install, not an import error.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, cast

import numpy as np

from rotipbot.exceptions import CalibrationError, RotipbotError
from rotipbot.geometry import rotation_about, se3
from rotipbot.hardware.interfaces import Clock, Device, WallClock
from rotipbot.hardware.rig import FINGERS, Rig, RigCalibration, load_rig_calibration
from rotipbot.hardware.safety import SafetyLimits, safe_stop, supervise
from rotipbot.sensor import load_calibration

FORMAT = "rotipbot-cell"
VERSION = 1
ROLES = ("tip_motors", "gripper", "tactile", "arm", "camera")  # connected in this order, released in reverse


class CellFileError(CalibrationError):
    pass


@dataclass(frozen=True)
class CellFile:
    path: Path
    rig: RigCalibration
    devices: dict[str, Any]  # role -> settings (tactile: finger -> settings)
    look_poses: tuple[np.ndarray, ...] = ()  # T_W^E from which to look for the marker
    limits: SafetyLimits = SafetyLimits()


def _settings(cls: type, doc: dict[str, Any], where: str) -> Any:
    """A driver's config dataclass from a cell file's entry, naming unknown keys."""
    known = {f.name for f in fields(cls)}
    extra = sorted(set(doc) - known - {"driver"})
    if extra:
        raise CellFileError(f"{where}: unknown settings {extra} (known: {sorted(known)})")
    try:
        return cls(**{k: v for k, v in doc.items() if k != "driver"})
    except (TypeError, ValueError) as exc:
        raise CellFileError(f"{where}: {exc}") from exc


def load_cell(path: str | os.PathLike[str]) -> CellFile:
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise CellFileError(f"cannot read cell file {p}: {exc}") from exc
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CellFileError(
            f"{p}: not a cell file (format {doc.get('format') if isinstance(doc, dict) else None!r}, expected {FORMAT!r})"
        )
    if doc.get("version") != VERSION:
        raise CellFileError(
            f"{p}: version {doc.get('version')!r} is not supported (this rotipbot reads {VERSION})"
        )
    known = {"format", "version", "rig_calibration", "look_poses", "safety", *ROLES}
    unknown = sorted(set(doc) - known)
    if unknown:
        raise CellFileError(
            f"{p}: unknown entries {unknown} (known: {', '.join(sorted(known - {'format', 'version'}))})"
        )
    if "rig_calibration" not in doc:
        raise CellFileError(f"{p}: missing rig_calibration (the rig.json measured on this cell)")
    rig = load_rig_calibration(p.parent / str(doc["rig_calibration"]))
    devices: dict[str, Any] = {}
    for role in ROLES:
        entry = doc.get(role)
        if entry is None:
            continue
        entries = entry if role == "tactile" else {role: entry}
        if role == "tactile" and set(entries) != set(FINGERS):
            raise CellFileError(f"{p}: tactile must name the fingers {FINGERS}, got {sorted(entries)}")
        for name, e in entries.items():
            if not isinstance(e, dict) or not isinstance(e.get("driver"), str):
                raise CellFileError(f"{p}: {role}{'.' + name if role == 'tactile' else ''} needs a 'driver'")
        devices[role] = entry
    return CellFile(
        p, rig, devices, _look_poses(doc.get("look_poses", []), p), _limits(doc.get("safety", {}), p)
    )


def _look_poses(doc: Any, p: Path) -> tuple[np.ndarray, ...]:
    from rotipbot.hardware.ur import pose_to_matrix  # UR notation, which the cell's users read

    try:
        v = np.asarray(doc, np.float64).reshape(-1, 6)
    except (TypeError, ValueError):
        raise CellFileError(
            f"{p}: look_poses must be a list of [x, y, z, rx, ry, rz] poses, got {doc!r}"
        ) from None
    if not np.all(np.isfinite(v)):
        raise CellFileError(f"{p}: look_poses must be finite")
    return tuple(pose_to_matrix(x) for x in v)


def _limits(doc: Any, p: Path) -> SafetyLimits:
    if not isinstance(doc, dict):
        raise CellFileError(f"{p}: safety must be an object of SafetyLimits settings")
    limits = _settings(SafetyLimits, {**doc, "driver": None}, f"{p}: safety")
    return cast(SafetyLimits, limits)


def _source(cell: CellFile, value: str) -> str:
    """A device path as written, or a file relative to the cell file (recordings in tests and replays)."""
    q = cell.path.parent / value
    return str(q) if not value.startswith("/dev/") and q.exists() else value


@dataclass
class CellDevices:
    """The drivers a cell file names, built but not connected."""

    devices: dict[str, Device] = field(default_factory=dict)


def build_devices(cell: CellFile, clock: Clock | None = None) -> CellDevices:
    """The drivers, not yet connected; ``clock`` stamps the tactile frames (wall time unless
    a dry run puts them on the simulator's real-time clock)."""
    out = CellDevices()
    for role, entry in cell.devices.items():
        if role == "tactile":
            continue
        driver = entry["driver"]
        if role == "camera" and driver == "realsense-d435":
            from rotipbot.hardware.realsense import RealSenseCamera, RealSenseConfig

            if entry.get("playback"):
                entry = {**entry, "playback": _source(cell, str(entry["playback"]))}
            out.devices["camera"] = RealSenseCamera(_settings(RealSenseConfig, entry, f"{cell.path}: camera"))
        elif role == "gripper" and driver == "robotiq-2f85":
            from rotipbot.hardware.robotiq import RobotiqConfig, RobotiqGripper

            out.devices["gripper"] = RobotiqGripper(_settings(RobotiqConfig, entry, f"{cell.path}: gripper"))
        elif role == "arm" and driver == "ur5e":
            from rotipbot.hardware.ur import URArm, URConfig, URWrench

            arm = URArm(_settings(URConfig, entry, f"{cell.path}: arm"))
            out.devices["arm"], out.devices["wrench"] = arm, URWrench(arm)
        elif role == "tip_motors" and driver == "dynamixel":
            from rotipbot.hardware.dynamixel import (
                DynamixelBus,
                DynamixelConfig,
                DynamixelTipMotor,
            )

            bus = DynamixelBus(
                _settings(
                    DynamixelConfig,
                    {**entry, "port": _source(cell, entry.get("port", ""))},
                    f"{cell.path}: tip_motors",
                )
            )
            for finger in FINGERS:
                out.devices[f"motor.{finger}"] = DynamixelTipMotor(bus, finger)
        else:
            raise CellFileError(f"{cell.path}: no driver {driver!r} for {role}")
    if "tactile" in cell.devices:
        from rotipbot.hardware.rotip import RoTipCamera, RoTipCameraConfig

        for finger in FINGERS:
            entry = cell.devices["tactile"][finger]
            if entry["driver"] != "rotip-camera":
                raise CellFileError(f"{cell.path}: no driver {entry['driver']!r} for tactile.{finger}")
            cfg = _settings(
                RoTipCameraConfig,
                {**entry, "source": _source(cell, str(entry.get("source", "")))},
                f"{cell.path}: tactile.{finger}",
            )
            out.devices[f"tactile.{finger}"] = RoTipCamera(
                cfg, camera_pose(cell.rig, finger, out.devices.get(f"motor.{finger}")), clock=clock
            )
    return out


def camera_pose(rig: RigCalibration, finger: str, motor: Any) -> Callable[[], tuple[float, np.ndarray]]:
    """(spin, T_E_C) of a tip's camera now: the finger's mount turned by the motor's angle,
    then back from the tip frame (at the membrane's centre) to the camera."""
    centre = load_calibration(rig.tactile_sensor).membrane.centre
    T_E_F = rig.T_E_finger[finger]

    def pose() -> tuple[float, np.ndarray]:
        spin = float(motor.read().angle) if motor is not None and motor.is_connected else 0.0
        return spin, T_E_F @ se3.make(rotation_about("z", spin)) @ se3.make(p=-centre)

    return pose


def _summary(reading: Any) -> str:
    if hasattr(reading, "depth"):
        valid = reading.depth[reading.depth > 0]
        median = f"{float(np.median(valid)):.3f} m" if valid.size else "none"
        return f"colour {reading.rgb.shape[1]}x{reading.rgb.shape[0]}, depth median {median}, fx {reading.K[0, 0]:.1f}"
    if hasattr(reading, "image"):
        return f"frame {reading.image.shape[1]}x{reading.image.shape[0]}, reference {'yes' if reading.reference is not None else 'no'}"
    if reading is None:
        return "connected, no frame yet"
    return ", ".join(f"{k}={v:.4g}" for k, v in vars(reading).items() if isinstance(v, (int, float)))


def check_cell(cell: CellFile, wait_s: float = 0.5) -> list[dict[str, str]]:
    """Connect each device in the safe order, read it once, release it: what works."""
    built = build_devices(cell)
    rows: list[dict[str, str]] = []
    connected: list[Any] = []  # each role's device, read through its own interface
    try:
        for name, dev in built.devices.items():
            dev = cast(Any, dev)
            try:
                dev.connect()
                connected.append(dev)
                reading = dev.read()
                t_end = time.monotonic() + wait_s
                while reading is None and time.monotonic() < t_end:
                    time.sleep(0.02)
                    reading = dev.read()
                rows.append({"device": name, "status": "ok", "detail": _summary(reading)})
            except RotipbotError as exc:
                rows.append({"device": name, "status": "error", "detail": str(exc)})
    finally:
        for dev in reversed(connected):
            try:
                dev.disconnect()
            except RotipbotError as exc:
                rows.append({"device": type(dev).__name__, "status": "error", "detail": f"on release: {exc}"})
    return rows


RIG_DEVICES = (
    "arm",
    "wrench",
    "gripper",
    "motor.active",
    "motor.passive",
    "tactile.active",
    "tactile.passive",
    "camera",
)


@contextmanager
def connected_rig(cell: CellFile, devices: dict[str, Device], clock: Clock | None = None) -> Iterator[Rig]:
    """Connect every device, yield the supervised rig, and on the way out (an error and
    Ctrl-C included) stop the arm, hold the tips and disconnect in reverse order, the
    gripper last to let go of nothing: it keeps what it holds."""
    missing = [d for d in RIG_DEVICES if d not in devices]
    if missing:
        raise CellFileError(
            f"{cell.path}: an episode needs every device; the cell has no {', '.join(missing)}"
        )
    connected: list[Device] = []
    rig: Rig | None = None
    try:
        for name, dev in devices.items():
            try:
                dev.connect()
            except RotipbotError as exc:
                raise RotipbotError(f"{name}: {exc}") from exc
            connected.append(dev)
        d = cast(dict[str, Any], devices)
        rig = Rig(
            clock=clock or WallClock(),
            arm=d["arm"],
            gripper=d["gripper"],
            motors={f: d[f"motor.{f}"] for f in FINGERS},
            tactile={f: d[f"tactile.{f}"] for f in FINGERS},
            camera=d["camera"],
            wrench=d["wrench"],
            calibration=cell.rig,
        )
        yield supervise(rig, cell.limits)
    finally:
        problems = safe_stop(rig) if rig is not None else []
        for dev in reversed(connected):
            try:
                dev.disconnect()
            except RotipbotError as exc:
                problems.append(f"{type(dev).__name__} on release: {exc}")
        if problems:
            warnings.warn("the cell was not left fully safe: " + "; ".join(problems), stacklevel=2)
