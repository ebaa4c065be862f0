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

import numpy as np

from rotipbot._atomic import write_json
from rotipbot.exceptions import CalibrationError
from rotipbot.sensor.model import Intrinsics, Membrane, RoTipModel

FORMAT = "rotipbot-sensor-calibration"
VERSION = 1
DEFAULT_SENSOR = "rotip_default"


def shipped_sensors() -> list[str]:
    root = resources.files("rotipbot.sensor") / "data"
    return sorted(p.name for p in root.iterdir() if (p / "calibration.json").is_file())


def calibration_file(source: str | os.PathLike[str]) -> Path:
    """The calibration file a source names: a file, a sensor folder or a shipped sensor's name
    (the folder also holds the sensor's other files, e.g. its optics)."""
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
        raise CalibrationError(
            f"{where}: '{key}' must be {getattr(kind, '__name__', kind)}, got {type(val).__name__}"
        )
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
        raise CalibrationError(
            f"{where}: unsupported version {doc.get('version')!r} (this rotipbot reads {VERSION})"
        )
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
        distortion=_numbers(intr, "distortion", f"{where}.intrinsics")
        if "distortion" in intr
        else (0.0,) * 5,
    )
    membrane = Membrane(
        radius=float(_get(mem, "radius", num, f"{where}.membrane")),
        cylinder_length=float(_get(mem, "cylinder_length", num, f"{where}.membrane")),
        offset=_numbers(mem, "offset", f"{where}.membrane", 3),  # type: ignore[arg-type]
    )
    model = RoTipModel(intrinsics=intrinsics, membrane=membrane, name=str(doc.get("name", "rotip")))
    check_plausible(model, where)
    return model


def check_plausible(model: RoTipModel, where: str = "calibration") -> None:
    """Values a real RoTip can have, and a back-projection that projects back onto its
    pixels: a file can be well-formed and still describe no sensor."""
    i, m = model.intrinsics, model.membrane
    for key, v, lo, hi in (
        ("intrinsics.fx", i.fx, 0.05 * i.width, 20 * i.width),
        ("intrinsics.fy", i.fy, 0.05 * i.height, 20 * i.height),
        ("intrinsics.cx", i.cx, 0.0, i.width),
        ("intrinsics.cy", i.cy, 0.0, i.height),
        ("membrane.radius", m.radius, 0.001, 0.1),
        ("membrane.cylinder_length", m.cylinder_length, 0.0, 0.2),
        ("membrane.offset[2]", m.offset[2], 0.0, 0.2),
        ("image.width", i.width, 16, 8192),
        ("image.height", i.height, 16, 8192),
    ):
        if not lo <= v <= hi:
            raise CalibrationError(f"{where}: {key} = {v:.6g} is implausible (expected {lo:.6g}..{hi:.6g})")
    if any(abs(d) > 50.0 for d in i.distortion):
        raise CalibrationError(
            f"{where}: intrinsics.distortion {list(i.distortion)} is implausible (|coefficient| <= 50)"
        )
    gu, gv = np.meshgrid(np.linspace(0, i.width - 1, 17), np.linspace(0, i.height - 1, 13))
    px = np.column_stack([gu.ravel(), gv.ravel()])
    bp = model.backproject(px)
    if bp.valid.mean() < 0.1:
        raise CalibrationError(
            f"{where}: only {bp.valid.mean():.0%} of the pixels see the membrane; the intrinsics or membrane are wrong"
        )
    with np.errstate(all="ignore"):
        back = model.project(bp.points[bp.valid])
    err = np.linalg.norm(back - px[bp.valid], axis=1)
    if not np.all(np.isfinite(err)) or err.max() > 0.5:
        raise CalibrationError(
            f"{where}: back-projected pixels do not project back (worst {np.nanmax(err):.3g} px); the distortion is not invertible here"
        )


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
    path = calibration_file(source)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CalibrationError(f"{path}: not valid JSON ({exc})") from exc
    return from_dict(doc, where=str(path))


def save_calibration(model: RoTipModel, path: str | os.PathLike[str], notes: str = "") -> Path:
    return write_json(path, to_dict(model, notes))
