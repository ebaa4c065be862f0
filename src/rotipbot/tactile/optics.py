"""A sensor's optical parameters, shipped beside its geometric calibration (``optics.json``)."""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

from rotipbot._atomic import write_json
from rotipbot.exceptions import CalibrationError
from rotipbot.sensor.calibration import calibration_file

FORMAT = "rotipbot-sensor-optics"


@dataclass(frozen=True)
class Led:
    angle_deg: float  # position on the ring around the camera
    rgb: tuple[float, float, float]


@dataclass(frozen=True)
class Optics:
    leds: tuple[Led, ...]
    led_ring_radius: float
    ambient: float
    diffuse: float
    specular: float
    shininess: float
    membrane_rgb: tuple[float, float, float]
    vignetting: float
    noise_std: float  # grey levels
    smoothing_px: float  # the elastomer rounds sharp indenters over this many pixels
    contact_threshold: float  # m of indentation that counts as contact
    exposure: float = 225.0  # grey level of the brightest background pixels (the camera's exposure)
    drape_px: float = 0.0  # the elastomer's elastic spread: shading changes this far beyond the contact...
    drape: float = 0.0  # ...with this share of the indentation (0: none)


def load_optics(sensor: str | os.PathLike[str] = "rotip_default") -> Optics:
    """Optics of a sensor folder, or of the shipped sensor of that name."""
    path = Path(calibration_file(sensor)).parent / "optics.json"
    if not path.is_file():
        raise CalibrationError(f"no optics.json beside the calibration of '{sensor}' ({path})")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        if doc.get("format") != FORMAT or doc.get("version") != 1:
            raise CalibrationError(f"{path}: expected format '{FORMAT}' version 1")
        leds = tuple(Led(float(led["angle_deg"]), tuple(float(c) for c in led["rgb"])) for led in doc["leds"])  # type: ignore[misc]
        keys = (
            "led_ring_radius",
            "ambient",
            "diffuse",
            "specular",
            "shininess",
            "vignetting",
            "noise_std",
            "smoothing_px",
            "contact_threshold",
        )
        vals = {k: float(doc[k]) for k in keys}
        vals.update(
            {k: float(doc.get(k, d)) for k, d in (("exposure", 225.0), ("drape_px", 0.0), ("drape", 0.0))}
        )
        rgb = tuple(float(c) for c in doc["membrane_rgb"])
    except (KeyError, TypeError, ValueError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CalibrationError(f"{path}: malformed optics ({exc})") from exc
    if not leds or len(rgb) != 3 or any(len(led.rgb) != 3 for led in leds):
        raise CalibrationError(f"{path}: need at least one LED and RGB triples")
    if (
        not all(math.isfinite(v) for v in (*vals.values(), *rgb, *(c for led in leds for c in led.rgb)))
        or not 0 < vals["exposure"] <= 255
    ):
        raise CalibrationError(f"{path}: optics values must be finite and the exposure in (0, 255]")
    return Optics(leds=leds, membrane_rgb=rgb, **vals)  # type: ignore[arg-type]


def save_optics(optics: Optics, folder: str | os.PathLike[str], notes: str = "") -> Path:
    """``folder/optics.json``, in the format :func:`load_optics` reads."""
    doc = {"format": FORMAT, "version": 1, **asdict(optics), "notes": notes}
    doc["leds"] = [{"angle_deg": led.angle_deg, "rgb": list(led.rgb)} for led in optics.leds]
    return write_json(Path(folder) / "optics.json", doc)
