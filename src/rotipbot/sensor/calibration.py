"""The sensor calibration file: a versioned JSON document, validated on load.

Format ``rotipbot-sensor-calibration`` version 1 (lengths in metres, pixels for intrinsics)::

    {
      "format": "rotipbot-sensor-calibration",
      "version": 1,
      "name": "rotip_default",
      "image": {"width": 640, "height": 480},
      "intrinsics": {"fx": 240.0, "fy": 240.0, "cx": 319.5, "cy": 239.5,
                     "distortion": [0, 0, 0, 0, 0]},
      "membrane": {"radius": 0.012, "cylinder_length": 0.018,
                   "offset": [0.0, 0.0, 0.022]},
      "notes": "free text: where the numbers came from"
    }

Shipped sensors live as package data, one folder each (``data/<name>/calibration.json``),
so later per-sensor assets (background frames) sit beside their calibration.
"""

from __future__ import annotations

import json
import os
from importlib import resources
from pathlib import Path
from typing import Any

from rotipbot._atomic import write_json
from rotipbot.exceptions import CalibrationError
from rotipbot.sensor.model import Intrinsics, Membrane, RoTipModel

FORMAT = "rotipbot-sensor-calibration"
VERSION = 1
DEFAULT_SENSOR = "rotip_default"


def shipped_sensors() -> list[str]:
    root = resources.files("rotipbot.sensor") / "data"
    return sorted(p.name for p in root.iterdir() if (p / "calibration.json").is_file())


def _resolve(source: str | os.PathLike[str]) -> Path:
    path = Path(source)
    if path.is_file():
        return path
    if path.is_dir() and (path / "calibration.json").is_file():
        return path / "calibration.json"
    packaged = resources.files("rotipbot.sensor") / "data" / str(source) / "calibration.json"
    if packaged.is_file():
        return Path(str(packaged))
    raise CalibrationError(
        f"no calibration file at '{source}' and no shipped sensor of that name (shipped: {', '.join(shipped_sensors())})"
    )


def _get(doc: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str) -> Any:
    if key not in doc:
        raise CalibrationError(f"{where}: missing key '{key}'")
    val = doc[key]
    if isinstance(val, bool) or not isinstance(val, kind):
        raise CalibrationError(f"{where}: '{key}' must be {getattr(kind, '__name__', kind)}, got {type(val).__name__}")
    return val


def _numbers(doc: dict[str, Any], key: str, where: str, length: int | None = None) -> tuple[float, ...]:
    vals = _get(doc, key, list, where)
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
        raise CalibrationError(f"{where}: '{key}' must be a list of numbers")
    if length is not None and len(vals) != length:
        raise CalibrationError(f"{where}: '{key}' must have {length} numbers, got {len(vals)}")
    return tuple(float(v) for v in vals)


def from_dict(doc: Any, where: str = "calibration") -> RoTipModel:
    """Build a model from a parsed calibration document, naming the first thing wrong."""
    if not isinstance(doc, dict):
        raise CalibrationError(f"{where}: top level must be a JSON object")
    if doc.get("format") != FORMAT:
        raise CalibrationError(f"{where}: 'format' must be '{FORMAT}', got {doc.get('format')!r}")
    if doc.get("version") != VERSION:
        raise CalibrationError(f"{where}: unsupported version {doc.get('version')!r} (this rotipbot reads {VERSION})")
    img = _get(doc, "image", dict, where)
    intr = _get(doc, "intrinsics", dict, where)
    mem = _get(doc, "membrane", dict, where)
    num = (int, float)
    intrinsics = Intrinsics(
        fx=float(_get(intr, "fx", num, f"{where}.intrinsics")),
        fy=float(_get(intr, "fy", num, f"{where}.intrinsics")),
        cx=float(_get(intr, "cx", num, f"{where}.intrinsics")),
        cy=float(_get(intr, "cy", num, f"{where}.intrinsics")),
        width=_get(img, "width", int, f"{where}.image"),
        height=_get(img, "height", int, f"{where}.image"),
        distortion=_numbers(intr, "distortion", f"{where}.intrinsics") if "distortion" in intr else (0.0,) * 5,
    )
    membrane = Membrane(
        radius=float(_get(mem, "radius", num, f"{where}.membrane")),
        cylinder_length=float(_get(mem, "cylinder_length", num, f"{where}.membrane")),
        offset=_numbers(mem, "offset", f"{where}.membrane", 3),  # type: ignore[arg-type]
    )
    return RoTipModel(intrinsics=intrinsics, membrane=membrane, name=str(doc.get("name", "rotip")))


def to_dict(model: RoTipModel, notes: str = "") -> dict[str, Any]:
    i, m = model.intrinsics, model.membrane
    doc: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "name": model.name,
        "image": {"width": i.width, "height": i.height},
        "intrinsics": {"fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy, "distortion": list(i.distortion)},
        "membrane": {"radius": m.radius, "cylinder_length": m.cylinder_length, "offset": list(m.offset)},
    }
    if notes:
        doc["notes"] = notes
    return doc


def load_calibration(source: str | os.PathLike[str] = DEFAULT_SENSOR) -> RoTipModel:
    """Load a calibration from a file, a sensor folder, or the name of a shipped sensor."""
    path = _resolve(source)
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise CalibrationError(f"{path}: not valid JSON ({exc})") from exc
    return from_dict(doc, where=str(path))


def save_calibration(model: RoTipModel, path: str | os.PathLike[str], notes: str = "") -> Path:
    return write_json(path, to_dict(model, notes))
