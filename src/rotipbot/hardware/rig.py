"""The devices a RoTipBot cell consists of, and the cell constants a lab calibrates once.

The strategy receives a :class:`Rig` and nothing else; the simulator builds one from its
own devices (and writes its own calibration), a real cell from its drivers and a
``rig.json`` measured on the robot.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rotipbot._atomic import write_json
from rotipbot.exceptions import CalibrationError
from rotipbot.hardware.interfaces import (
    Arm,
    Clock,
    Gripper,
    RGBDCamera,
    TactileSensor,
    TipMotor,
    WrenchSensor,
)

FORMAT = "rotipbot-rig-calibration"
VERSION = 1
FINGERS = ("active", "passive")


def _rigid(T: Any, name: str) -> NDArray[np.float64]:
    try:
        M = np.asarray(T, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"{name} must be a 4x4 matrix of numbers ({exc})") from exc
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise CalibrationError(f"{name} must be a finite 4x4 transform, got shape {M.shape}")
    R = M[:3, :3]
    if (
        not np.allclose(R.T @ R, np.eye(3), atol=1e-6)
        or np.linalg.det(R) < 0
        or not np.allclose(M[3], [0, 0, 0, 1])
    ):
        raise CalibrationError(
            f"{name} is not a rigid transform (rotation not orthonormal or last row not 0 0 0 1)"
        )
    if np.linalg.norm(M[:3, 3]) > 1.0:
        raise CalibrationError(
            f"{name} puts its frame {np.linalg.norm(M[:3, 3]):.2f} m away: expected metres, under 1 m on a gripper"
        )
    return M


@dataclass(frozen=True)
class RigCalibration:
    """Cell constants (metres, 4x4 transforms):

    - ``T_E_camera``: the wrist RGB-D camera in the end-effector frame (hand-eye calibration);
    - ``finger_spacing``: between the tips' axes while feeding (continuous adjustment's l);
    - ``T_E_finger``: each finger's tip frame at spin 0 (mount, at the feeding width);
    - ``marker_length``: side of the printed ArUco marker's black square;
    - ``T_M_T``: the marker to the target pose of the end-effector at the stack's corner;
    - ``tactile_sensor``: the shipped sensor name or calibration file of the tips.
    """

    T_E_camera: NDArray[np.float64]
    finger_spacing: float
    T_E_finger: Mapping[str, NDArray[np.float64]]
    marker_length: float
    T_M_T: NDArray[np.float64]
    tactile_sensor: str = "rotip_default"

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_E_camera", _rigid(self.T_E_camera, "T_E_camera"))
        object.__setattr__(self, "T_M_T", _rigid(self.T_M_T, "T_M_T"))
        if set(self.T_E_finger) != set(FINGERS):
            raise CalibrationError(
                f"T_E_finger must name the fingers {FINGERS}, got {sorted(self.T_E_finger)}"
            )
        object.__setattr__(
            self, "T_E_finger", {n: _rigid(self.T_E_finger[n], f"T_E_finger.{n}") for n in FINGERS}
        )
        if not 0.005 <= float(self.finger_spacing) <= 0.2:
            raise CalibrationError(f"finger_spacing must be 5-200 mm (metres), got {self.finger_spacing}")
        if not 0.003 <= float(self.marker_length) <= 0.3:
            raise CalibrationError(f"marker_length must be 3-300 mm (metres), got {self.marker_length}")
        if not isinstance(self.tactile_sensor, str) or not self.tactile_sensor:
            raise CalibrationError("tactile_sensor must name a shipped sensor or a calibration file")

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "T_E_camera": self.T_E_camera.tolist(),
            "finger_spacing": float(self.finger_spacing),
            "T_E_finger": {n: self.T_E_finger[n].tolist() for n in FINGERS},
            "marker_length": float(self.marker_length),
            "T_M_T": self.T_M_T.tolist(),
            "tactile_sensor": self.tactile_sensor,
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        return write_json(path, self.to_dict())


def rig_calibration_from_dict(doc: Mapping[str, Any], source: str = "rig calibration") -> RigCalibration:
    if doc.get("format") != FORMAT:
        raise CalibrationError(
            f"{source}: not a rig calibration (format {doc.get('format')!r}, expected {FORMAT!r})"
        )
    if doc.get("version") != VERSION:
        raise CalibrationError(
            f"{source}: version {doc.get('version')!r} is not supported (this rotipbot reads {VERSION})"
        )
    keys = ("T_E_camera", "finger_spacing", "T_E_finger", "marker_length", "T_M_T")
    missing = [k for k in keys if k not in doc]
    if missing:
        raise CalibrationError(f"{source}: missing {', '.join(missing)}")
    try:
        return RigCalibration(
            T_E_camera=doc["T_E_camera"],
            finger_spacing=float(doc["finger_spacing"]),
            T_E_finger=dict(doc["T_E_finger"]),
            marker_length=float(doc["marker_length"]),
            T_M_T=doc["T_M_T"],
            tactile_sensor=str(doc.get("tactile_sensor", "rotip_default")),
        )
    except CalibrationError as exc:
        raise CalibrationError(f"{source}: {exc}") from exc
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"{source}: malformed ({exc})") from exc


def load_rig_calibration(path: str | os.PathLike[str]) -> RigCalibration:
    p = Path(path)
    if not p.is_file():
        raise CalibrationError(f"rig calibration {p} does not exist")
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except ValueError as exc:  # bad JSON or not UTF-8
        raise CalibrationError(f"{p}: not valid JSON ({exc})") from exc
    if not isinstance(doc, dict):
        raise CalibrationError(f"{p}: expected a JSON object")
    return rig_calibration_from_dict(doc, str(p))


@dataclass
class Rig:
    """Everything the strategy may use: the devices and the cell's calibration."""

    clock: Clock
    arm: Arm
    gripper: Gripper
    motors: dict[str, TipMotor]
    tactile: dict[str, TactileSensor]
    camera: RGBDCamera
    wrench: WrenchSensor
    calibration: RigCalibration

    def __post_init__(self) -> None:
        for what, devs in (("motors", self.motors), ("tactile", self.tactile)):
            if set(devs) != set(FINGERS):
                raise CalibrationError(f"Rig.{what} must hold the fingers {FINGERS}, got {sorted(devs)}")
