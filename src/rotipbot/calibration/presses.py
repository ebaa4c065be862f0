"""Labelled data from a real sensor's own presses, for fine-tuning the segmenter to it.

The sensor calibration of Appendix D already presses flat surfaces at known poses; with
the calibrated sensor model each such press has an exact contact mask
(:func:`rotipbot.sensor.synthetic.plane_press_mask`), so a lab adapts the shipped model
to its sensor without hand-labelling. :func:`write_labelled_set` writes frames and masks
(from presses or any other exact source) in the layout ``train segmentation`` reads.

Press manifest (JSON)::

    {"reference": "free.png",                 # the tip free, same exposure
     "presses": [{"image": "p01.png", "normal_C": [0, 0.26, -0.97], "depth_m": 0.0012}, ...]}

``normal_C``: the pressed surface's normal in the camera frame, pointing at the sensor;
``depth_m``: how far the surface went in past first touching the membrane.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from rotipbot._atomic import write_json
from rotipbot.exceptions import CalibrationError
from rotipbot.perception.segmentation import check_image
from rotipbot.sensor.model import RoTipModel
from rotipbot.sensor.synthetic import plane_press_mask
from rotipbot.tactile.datasets import write_augmented


def write_labelled_set(
    out: Path,
    reference: NDArray[np.uint8],
    frames: Sequence[NDArray[np.uint8]],
    masks: Sequence[NDArray[np.bool_]],
    augmentations: int = 8,
    seed: int = 0,
    source: str = "",
) -> dict[str, Any]:
    """``out/train/{images,references,masks}``: each frame with the sensor's reference and
    its mask, plus ``augmentations - 1`` flipped/rotated/cropped copies of the three."""
    if len(frames) != len(masks) or not frames:
        raise CalibrationError(
            f"need as many masks as frames (at least one), got {len(frames)} frames and {len(masks)} masks"
        )
    ref = check_image(reference, np.shape(reference)[:2])
    rng = np.random.default_rng(seed)
    n = 0
    for i, (img, mask) in enumerate(zip(frames, masks)):
        img = check_image(img, ref.shape[:2])
        m = np.asarray(mask, bool)
        if m.shape != ref.shape[:2]:
            raise CalibrationError(f"mask {i} is {m.shape}, the frames are {ref.shape[:2]}")
        n += write_augmented(out / "train", i, img, ref, m, augmentations, rng)
    manifest = {
        "kind": "segmentation",
        "source": source,
        "counts": {"train": n, "val": 0},
        "frames": len(frames),
        "augmentations": augmentations,
        "seed": seed,
    }
    write_json(out / "manifest.json", manifest)
    return manifest


def _read_rgb(path: Path) -> NDArray[np.uint8]:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise CalibrationError(f"cannot read image {path}")
    return img[:, :, ::-1].copy()


@dataclass(frozen=True)
class Press:
    """A real frame of a flat surface pressed at a known pose (camera frame)."""

    image: NDArray[np.uint8]  # HxWx3 RGB
    normal_C: tuple[float, float, float]
    depth_m: float


def read_press_manifest(
    model: RoTipModel, manifest: str | os.PathLike[str]
) -> tuple[NDArray[np.uint8], list[Press]]:
    """The free tip's frame and the presses of a press manifest, checked against the sensor."""
    path = Path(manifest)
    try:
        doc = json.loads(path.read_text())
        ref_name, presses = doc["reference"], doc["presses"]
        items = [(p["image"], np.asarray(p["normal_C"], float), float(p["depth_m"])) for p in presses]
    except (OSError, KeyError, TypeError, ValueError) as exc:
        raise CalibrationError(
            f"{path}: not a press manifest ({exc}); see rotipbot.calibration.presses for the format"
        ) from exc
    if not items:
        raise CalibrationError(f"{path}: no presses listed")
    reference = check_image(_read_rgb(path.parent / ref_name), model.image_shape)
    out = []
    for name, normal, depth in items:
        if normal.shape != (3,) or not np.all(np.isfinite(normal)) or np.linalg.norm(normal) < 1e-9:
            raise CalibrationError(
                f"{path}: press {name}: normal_C must be a finite non-zero 3-vector, got {normal.tolist()}"
            )
        if not (0.0 < depth < model.membrane.radius):
            raise CalibrationError(
                f"{path}: press {name}: depth_m {depth} must lie in (0, {model.membrane.radius}) m"
            )
        out.append(
            Press(
                check_image(_read_rgb(path.parent / name), model.image_shape),
                tuple(float(v) for v in normal / np.linalg.norm(normal)),
                depth,
            )
        )  # type: ignore[arg-type]
    return reference, out


def press_masks(
    model: RoTipModel, manifest: str | os.PathLike[str]
) -> tuple[NDArray[np.uint8], list[NDArray[np.uint8]], list[NDArray[np.bool_]]]:
    """The reference, the press frames and their exact contact masks from a press manifest."""
    reference, presses = read_press_manifest(model, manifest)
    return (
        reference,
        [p.image for p in presses],
        [plane_press_mask(model, p.normal_C, p.depth_m) for p in presses],
    )
