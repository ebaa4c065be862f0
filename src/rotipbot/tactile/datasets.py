"""Tactile datasets with exact ground truth, written reproducibly from a seed.

Segmentation (Appendix A): contacts with smooth paper, textured fabrics, balls and sheet
stacks at varied angles, each with the sensor's no-contact frame, rendered with randomised
optics and camera effects (``tactile.randomise``) and augmented (flip, rotation, crop,
contrast), split 70:30 by base image so that no augmentation of a validation image is
trained on. Edges (Sec. IV-C): frames of sheet
edges and corners sliding over the active tip while it feeds, with YOLO labels, for
printer, coated and plastic sheets and several rotation speeds (motion blur).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from rotipbot._atomic import write_json
from rotipbot.exceptions import InvalidInputError
from rotipbot.geometry import rotation_about
from rotipbot.materials import get_material
from rotipbot.perception.edges import CROP, check_detector_input
from rotipbot.perception.learned import relative_image
from rotipbot.perception.window import contact_centre, crop_window
from rotipbot.sensor.model import RoTipModel
from rotipbot.tactile import scenes
from rotipbot.tactile.optics import Optics
from rotipbot.tactile.randomise import Appearance, Randomisation, draw_optics, drift
from rotipbot.tactile.render import Box, TactileRenderer

Progress = Callable[[Iterable[Any]], Iterable[Any]]


def _normal(rng: np.random.Generator, max_tilt_deg: float) -> NDArray[np.float64]:
    tilt = math.radians(rng.uniform(0.0, max_tilt_deg))
    return (
        rotation_about("z", rng.uniform(0, 2 * math.pi))
        @ rotation_about("x", tilt)
        @ np.array([0.0, 0.0, -1.0])
    )


def write_png(path: Path, img: NDArray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    ok = cv2.imwrite(str(path), img[:, :, ::-1] if img.ndim == 3 else img)
    if not ok:
        raise OSError(f"could not write {path}")


@dataclass(frozen=True)
class SegmentationSetConfig:
    """``scenes``: shares of flat surfaces, fabrics, balls, sheet stacks and no contact."""

    base_images: int = 400
    augmentations: int = 5  # images per base image, the original included
    val_fraction: float = 0.3
    max_tilt_deg: float = 50.0
    press_range: tuple[float, float] = (0.0008, 0.0025)
    scenes: tuple[tuple[str, float], ...] = (
        ("flat", 0.3),
        ("fabric", 0.25),
        ("ball", 0.2),
        ("stack", 0.2),
        ("empty", 0.05),
    )
    randomisation: Randomisation | None = Randomisation()  # None: the sensor's own optics only
    seed: int = 0


def augment(
    images: Sequence[NDArray[np.uint8]], masks: Sequence[NDArray[np.uint8]], rng: np.random.Generator
) -> tuple[list[NDArray[np.uint8]], list[NDArray[np.uint8]]]:
    """Flip, rotation, crop and contrast, applied alike to the images (a frame and its
    reference) and the masks (contact, and sheet edges where labelled)."""
    h, w = masks[0].shape
    flips = [rng.random() < 0.5, rng.random() < 0.5]
    scale = rng.uniform(1.0, 1.18)  # a crop of 85-100 % of the frame, resized back
    M = cv2.getRotationMatrix2D(
        (w / 2 + rng.uniform(-20, 20), h / 2 + rng.uniform(-15, 15)), rng.uniform(-20, 20), scale
    )
    alpha, beta = rng.uniform(0.8, 1.25), rng.uniform(-20, 20)

    def warp(a: NDArray[np.uint8], interpolation: int) -> NDArray[np.uint8]:
        a = a[:, ::-1] if flips[0] else a
        a = a[::-1] if flips[1] else a
        return cv2.warpAffine(
            np.ascontiguousarray(a), M, (w, h), flags=interpolation, borderMode=cv2.BORDER_REFLECT
        )

    out = [
        np.clip(warp(im, cv2.INTER_LINEAR).astype(np.float32) * alpha + beta, 0, 255).astype(np.uint8)
        for im in images
    ]
    return out, [warp(m, cv2.INTER_NEAREST) for m in masks]


def _scene(
    model: RoTipModel, kind: str, cfg: SegmentationSetConfig, rng: np.random.Generator
) -> NDArray[np.float32]:
    if kind == "empty":
        return np.zeros(model.image_shape, np.float32)
    spin = rng.uniform(0, 2 * math.pi)
    if kind == "ball":
        return scenes.press(
            model,
            _normal(rng, cfg.max_tilt_deg),
            rng.uniform(0.0003, 0.0015),
            scenes.sphere(rng.uniform(0.002, 0.008)),
            spin=spin,
        ).depth
    if kind == "stack":
        n = int(rng.integers(1, 5))
        edges = [(float(o), float(rng.uniform(-0.3, 0.3))) for o in np.sort(rng.uniform(-0.004, 0.004, n))]
        field = scenes.sheet_stack(
            edges,
            get_material(str(rng.choice(["printer", "coated", "plastic"]))).thickness,
            corner=bool(rng.random() < 0.5),
        )
        return scenes.press(model, _normal(rng, 15.0), rng.uniform(*cfg.press_range), field, spin=spin).depth
    field = (
        scenes.woven(rng.uniform(0.6e-4, 2.5e-4), rng.uniform(0.8e-3, 2.5e-3))
        if kind == "fabric"
        else scenes.flat()
    )
    return scenes.press(
        model, _normal(rng, cfg.max_tilt_deg), rng.uniform(*cfg.press_range), field, spin=spin
    ).depth


def write_augmented(
    folder: Path,
    index: int | str,
    image: NDArray[np.uint8],
    reference: NDArray[np.uint8],
    mask: NDArray[np.bool_],
    augmentations: int,
    rng: np.random.Generator,
    edges: NDArray[np.bool_] | None = None,
) -> int:
    """``folder/{images,references,masks}/IIII_KK.png``: a frame, its sensor's reference and
    its mask (and, where the sheets' edges are known, ``edges/``: the pixels along each
    sheet's end), then ``augmentations - 1`` copies augmented alike; returns how many were
    written."""
    labels = [np.asarray(m, bool).astype(np.uint8) * 255 for m in (mask, edges) if m is not None]
    n = max(1, augmentations)
    stem = f"{index:04d}" if isinstance(index, int) else index
    for k in range(n):
        ims, ms = ([image, reference], labels) if k == 0 else augment([image, reference], labels, rng)
        name = f"{stem}_{k:02d}.png"
        write_png(folder / "images" / name, ims[0])
        write_png(folder / "references" / name, ims[1])
        for sub, m in zip(("masks", "edges"), ms):
            write_png(folder / sub / name, m)
    return n


def write_segmentation_set(
    model: RoTipModel,
    optics: Optics,
    out: Path,
    cfg: SegmentationSetConfig = SegmentationSetConfig(),
    progress: Progress = lambda x: x,
) -> dict[str, Any]:
    """``{train,val}/{images,references,masks}/NNNN_KK.png``: a frame, the same sensor's
    no-contact frame (rendered with the same drawn optics, its own noise) and the contact."""
    rng = np.random.default_rng(cfg.seed)
    kinds, shares = zip(*cfg.scenes)
    p = np.asarray(shares, float) / sum(shares)
    n_val = int(round(cfg.base_images * cfg.val_fraction))
    counts = {"train": 0, "val": 0}
    for i in progress(range(cfg.base_images)):
        split = "val" if i < n_val else "train"
        r = cfg.randomisation
        renderer = TactileRenderer(model, optics if r is None else draw_optics(optics, rng, r))
        depth = _scene(model, str(rng.choice(kinds, p=p)), cfg, rng)
        frame = renderer.render(depth, spin_rate=rng.choice([0.0, 0.0, math.radians(90)]), rng=rng)
        images = [frame.image, renderer.reference(rng)]
        if r is not None:
            look = Appearance.draw(model.image_shape, rng, r)
            images = [look.apply(images[0]), look.apply(drift(images[1], rng, r))]
        counts[split] += write_augmented(
            out / split, i, images[0], images[1], frame.mask, cfg.augmentations, rng
        )
    manifest = {
        "kind": "segmentation",
        "sensor": model.name,
        "counts": counts,
        "config": asdict(cfg),
        "masks": "PNG, 255 = contact",
        "references": "each frame's no-contact frame of the same (drawn) sensor",
    }
    write_json(out / "manifest.json", manifest)
    return manifest


@dataclass(frozen=True)
class EdgeSetConfig:
    materials: tuple[str, ...] = ("printer", "coated", "plastic")
    sequences: int = 12  # per material and speed
    frames_per_sequence: int = 12
    speeds_deg_s: tuple[float, ...] = (90.0, 180.0, 270.0)  # the paper's speed and 2x, 3x
    centre_jitter_px: float = 40.0
    straight_fraction: float = (
        0.35  # sequences of straight sheet ends: corners alone leave the edge class rare
    )
    val_fraction: float = 0.3
    input_mode: str = "rgb"  # or "relative": windows of the change against the no-contact frame
    seed: int = 0

    def __post_init__(self) -> None:
        check_detector_input(self.input_mode)


FPS = 30.0  # the sensor's stream (Sec. III-A)
SLIP = 0.85  # share of the tip's surface speed that the top sheet takes up


@dataclass(frozen=True)
class EdgeSequence:
    """Frames of sheet corners sliding over the active tip, with what made them.

    ``offsets[f, k]``: where sheet k's corner lies along the feed (a, metres) in frame f;
    ``spins[f]``: the tip angle of frame f; ``normal_C``: the stack's normal in the unspun
    camera frame; ``feed_per_frame``: metres of sheet per frame.
    """

    images: list[NDArray[np.uint8]]
    boxes: list[tuple]
    masks: list[NDArray[np.bool_]]
    offsets: NDArray[np.float64]
    spins: NDArray[np.float64]
    normal_C: NDArray[np.float64]
    feed_per_frame: float


def feed_per_frame(model: RoTipModel, speed_deg_s: float) -> float:
    """Metres of sheet per frame: the tip's surface speed, less slip."""
    return math.radians(speed_deg_s) * model.membrane.radius * SLIP / FPS


@dataclass(frozen=True)
class _Press:
    """How a sequence's stack meets the tip: normal (unspun camera frame), corner angle,
    first spin and press depth, drawn once per sequence."""

    normal_C: NDArray[np.float64]
    angle: float
    spin0: float
    depth: float

    @staticmethod
    def draw(rng: np.random.Generator) -> _Press:
        return _Press(
            _normal(rng, 12.0),
            rng.uniform(-0.25, 0.25),
            rng.uniform(0, 2 * math.pi),
            rng.uniform(0.0012, 0.0022),
        )


def _render(
    model: RoTipModel,
    renderer: TactileRenderer,
    material: str,
    speed_deg_s: float,
    offsets: NDArray[np.float64],
    press: _Press,
    rng: np.random.Generator,
    corner: bool = True,
) -> EdgeSequence:
    """Frames of sheets whose corners (or, without ``corner``, straight ends) lie at
    ``offsets[f]`` (bottom sheet first) while the tip spins."""
    thickness = get_material(material).thickness
    speed = math.radians(speed_deg_s)
    images, boxes, masks, spins = [], [], [], []
    for f, o in enumerate(offsets):
        spin = press.spin0 + f * speed / FPS
        field = scenes.sheet_stack([(float(x), press.angle) for x in o], thickness, corner=corner)
        c = scenes.press(model, press.normal_C, press.depth, field, spin=spin)
        frame = renderer.render(c.depth, c.surface_id, spin_rate=speed, rng=rng)
        images.append(frame.image)
        boxes.append(frame.boxes)
        masks.append(frame.mask)
        spins.append(spin)
    return EdgeSequence(
        images,
        boxes,
        masks,
        np.asarray(offsets),
        np.array(spins),
        press.normal_C,
        feed_per_frame(model, speed_deg_s),
    )


def edge_sequence(
    model: RoTipModel,
    renderer: TactileRenderer,
    material: str,
    speed_deg_s: float,
    n_frames: int,
    rng: np.random.Generator,
    straight_fraction: float = 0.0,
) -> EdgeSequence:
    """2-3 staggered corners (or, with probability ``straight_fraction``, straight sheet
    ends) sliding together across the active tip (detector training data)."""
    corner = bool(rng.random() >= straight_fraction)
    n = int(rng.integers(2, 4))
    offsets0 = -np.cumsum(rng.uniform(0.002, 0.005, n)) + rng.uniform(0.002, 0.006)
    press = _Press.draw(rng)
    offsets = offsets0[None, :] + feed_per_frame(model, speed_deg_s) * np.arange(n_frames)[:, None]
    return _render(model, renderer, material, speed_deg_s, offsets, press, rng, corner=corner)


def feeding_sequence(
    model: RoTipModel,
    renderer: TactileRenderer,
    material: str,
    speed_deg_s: float,
    n_sheets: int,
    rng: np.random.Generator,
    margin: float = 0.001,
) -> EdgeSequence:
    """A complete feeding of ``n_sheets`` sheets, one after another (Sec. IV-C).

    The stack's corners start together (0.5 mm scatter) just outside the contact; the tip
    rolls the top sheet until its corner has left the contact on the far side, then the
    next sheet, whose corner then appears: each fed sheet is one new edge crossing the tip.
    """
    press = _Press.draw(rng)
    reach = math.sqrt(2 * model.membrane.radius * press.depth)  # the contact's radius
    start = -(reach + margin) + rng.uniform(-0.0005, 0.0, n_sheets)
    feed = feed_per_frame(model, speed_deg_s)
    frames = []
    o = start.copy()
    for k in range(n_sheets - 1, -1, -1):  # the last sheet is the top one
        while o[k] < reach + margin:
            frames.append(o.copy())
            o[k] += feed
    frames.append(o.copy())
    return _render(model, renderer, material, speed_deg_s, np.array(frames), press, rng)


def write_edge_set(
    model: RoTipModel,
    optics: Optics,
    out: Path,
    cfg: EdgeSetConfig = EdgeSetConfig(),
    progress: Progress = lambda x: x,
) -> dict[str, Any]:
    """YOLO layout: images/{train,val}, labels/{train,val}, data.yaml (classes: edge, corner)."""
    rng = np.random.default_rng(cfg.seed)
    renderer = TactileRenderer(model, optics)
    # drawn on a generator of its own, so that both inputs' sets hold the same frames
    reference = (
        renderer.reference(np.random.default_rng([cfg.seed, 1])) if cfg.input_mode == "relative" else None
    )
    jobs = [(m, s, q) for m in cfg.materials for s in cfg.speeds_deg_s for q in range(cfg.sequences)]
    counts = {"train": 0, "val": 0}
    for material, speed, q in progress(jobs):
        split = "val" if q < int(round(cfg.sequences * cfg.val_fraction)) else "train"
        seq = edge_sequence(
            model, renderer, material, speed, cfg.frames_per_sequence, rng, cfg.straight_fraction
        )
        for f, (img, boxes, mask) in enumerate(zip(seq.images, seq.boxes, seq.masks)):
            write_window(
                out,
                split,
                f"{material}_{int(speed)}_{q:03d}_{f:02d}",
                img,
                boxes,
                mask,
                rng,
                cfg.centre_jitter_px,
                reference,
            )
            counts[split] += 1
    return write_edge_manifest(
        out,
        {"source": "analytic", "sensor": model.name, "counts": counts, "config": asdict(cfg)},
        cfg.input_mode,
    )


def write_window(
    out: Path,
    split: str,
    stem: str,
    image: NDArray[np.uint8],
    boxes: Sequence[Box],
    mask: NDArray[np.bool_],
    rng: np.random.Generator,
    jitter_px: float,
    reference: NDArray[np.uint8] | None = None,
) -> None:
    """One detector input and its YOLO labels: a window around the contact (its centroid,
    jittered so that the detector does not rely on exact centring) at full resolution; with
    the sensor's no-contact ``reference``, the window's change against it (``relative``)."""
    u, v = contact_centre(mask)
    centre = (u + rng.uniform(-jitter_px, jitter_px), v + rng.uniform(-jitter_px, jitter_px))
    win, (x0, y0) = crop_window(image, centre, CROP)
    if reference is not None:
        win = relative_image(win, crop_window(reference, centre, CROP)[0])
    write_png(out / "images" / split / f"{stem}.png", win)
    (out / "labels" / split).mkdir(parents=True, exist_ok=True)
    rows = [b.shifted(-x0, -y0).clipped(CROP, CROP) for b in boxes]
    (out / "labels" / split / f"{stem}.txt").write_text(
        "".join("%d %.6f %.6f %.6f %.6f\n" % b.yolo(CROP, CROP) for b in rows if b is not None)
    )


def write_edge_manifest(out: Path, manifest: dict[str, Any], input_mode: str) -> dict[str, Any]:
    """``data.yaml`` for ultralytics and ``manifest.json``, merged with what the folder
    already holds (analytic and simulated frames share one dataset, so they must show the
    detector the same ``input_mode``)."""
    path = out / "manifest.json"
    held = json.loads(path.read_text()) if path.exists() else {}
    if held.get("parts") and held.get("input_mode", "rgb") != input_mode:
        raise InvalidInputError(
            f"{out} holds {held.get('input_mode', 'rgb')} windows; {input_mode} ones cannot join them: use another --out"
        )
    (out / "data.yaml").write_text(
        f"path: {out.resolve()}\ntrain: images/train\nval: images/val\nnames:\n  0: edge\n  1: corner\n"
    )
    parts = held.get("parts", {})
    parts[manifest["source"]] = manifest
    counts = {k: sum(p["counts"][k] for p in parts.values()) for k in ("train", "val")}
    merged = {"kind": "edges", "input_mode": input_mode, "counts": counts, "parts": parts}
    write_json(path, merged)
    return merged
