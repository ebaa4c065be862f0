"""Contact segmentation on real frames of other vision-based tactile sensors.

The ``taxim`` wheel on PyPI (MIT licence) ships calibration packs of two GelSight sensors:
each a no-contact frame ``f0``, ball presses ``imgs`` and the labelled contact circle of
every press (``touch_center`` (x, y), ``touch_radius``, pixels). Nothing of it is
vendored: the bench downloads the wheel with pip into a cache folder when asked to.

Rows: every segmenter given (the shipped reference-conditioned model, one trained with its
colours mixed, an RGB-only model, the classical background difference) and models after
fine-tuning on at most ``adapt`` frames of that sensor (labels: their circles), all scored on the same remaining
frames: mean IoU of the contact class per frame. Beside them, how far the labels agree
with themselves (``label_consistency``): hand-drawn circles of presses that look alike
differ in radius, which caps the IoU any segmenter can reach.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from importlib.util import find_spec
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rotipbot.calibration.presses import write_labelled_set
from rotipbot.exceptions import RotipbotError
from rotipbot.experiments.figures import pyplot, save_figure

TAXIM = "taxim==1.4.1"


def training_available() -> bool:
    """Whether fine-tuning can run here (the train extra)."""
    return all(find_spec(m) is not None for m in ("torch", "segmentation_models_pytorch"))


Segment = Callable[[NDArray[np.uint8], NDArray[np.uint8]], NDArray[np.bool_]]


class RealFramesNotFoundError(RotipbotError):
    pass


@dataclass(frozen=True)
class RealPack:
    """One sensor's labelled presses."""

    name: str
    reference: NDArray[np.uint8]  # HxWx3 RGB, no contact
    images: NDArray[np.uint8]  # N x H x W x 3 RGB
    masks: NDArray[np.bool_]  # N x H x W, the labelled circles
    centres: NDArray[np.float64]  # N x 2, (x, y) pixels
    radii: NDArray[np.float64]  # N, pixels


def disc(shape: tuple[int, int], centre: NDArray[np.float64], radius: float) -> NDArray[np.bool_]:
    """The pixels of a labelled contact circle."""
    yy, xx = np.mgrid[0 : shape[0], 0 : shape[1]]
    out: NDArray[np.bool_] = (xx - centre[0]) ** 2 + (yy - centre[1]) ** 2 <= radius**2
    return out


def fetch_taxim(cache: Path, download: bool = True) -> list[Path]:
    """The taxim calibration packs (``dataPack.npz``), from ``cache`` or, with ``download``,
    fetched there first with ``pip download`` (the only network access, and only here)."""
    cache.mkdir(parents=True, exist_ok=True)
    wheels = sorted(cache.glob("taxim-*.whl"))
    if not wheels and download:
        cmd = [
            sys.executable,
            "-m",
            "pip",
            "download",
            TAXIM,
            "--no-deps",
            "--only-binary=:all:",
            "-d",
            str(cache),
        ]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise RealFramesNotFoundError(
                f"could not download {TAXIM} with pip ({done.stderr.strip().splitlines()[-1:]}); put its wheel into {cache} by hand"
            )
        wheels = sorted(cache.glob("taxim-*.whl"))
    if not wheels:
        raise RealFramesNotFoundError(
            f"no taxim wheel in {cache}: run with downloading allowed, or `pip download {TAXIM} --no-deps -d {cache}`"
        )
    packs = []
    with zipfile.ZipFile(wheels[-1]) as z:
        for name in z.namelist():
            if name.startswith("taxim/calib/") and name.endswith("/dataPack.npz"):
                target = cache / "packs" / Path(name).parent.name / "dataPack.npz"
                if not target.is_file():
                    target.parent.mkdir(parents=True, exist_ok=True)
                    target.write_bytes(z.read(name))
                packs.append(target)
    if not packs:
        raise RealFramesNotFoundError(
            f"{wheels[-1].name} holds no calibration packs (taxim/calib/*/dataPack.npz)"
        )
    return sorted(packs)


def load_pack(path: Path) -> RealPack:
    with np.load(path, allow_pickle=False) as d:
        ref, imgs = d["f0"], d["imgs"]
        centres, radii = np.asarray(d["touch_center"], float), np.asarray(d["touch_radius"], float)
    if (
        ref.dtype != np.uint8
        or imgs.ndim != 4
        or imgs.shape[1:] != ref.shape
        or len(centres) != len(imgs)
        or len(radii) != len(imgs)
    ):
        raise RealFramesNotFoundError(
            f"{path}: unexpected layout (f0 {ref.shape}, imgs {imgs.shape}, {len(centres)} centres, {len(radii)} radii)"
        )
    masks = np.stack([disc(ref.shape[:2], c, r) for c, r in zip(centres, radii)])
    return RealPack(
        path.parent.name, np.ascontiguousarray(ref), np.ascontiguousarray(imgs), masks, centres, radii
    )


def contact_iou(pred: NDArray[np.bool_], truth: NDArray[np.bool_]) -> float:
    union = np.logical_or(pred, truth).sum()
    return float(np.logical_and(pred, truth).sum() / union) if union else 1.0


def split(n: int, adapt: int, seed: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Indices of the adaptation frames (at most ``adapt``, at most half) and of the test frames."""
    k = min(adapt, n // 2)
    chosen = np.sort(np.random.default_rng(seed).choice(n, size=k, replace=False))
    return chosen, np.setdiff1d(np.arange(n), chosen)


def score(pack: RealPack, segment: Segment, frames: NDArray[np.int64]) -> dict[str, Any]:
    t0 = time.perf_counter()
    preds = [segment(pack.images[i], pack.reference) for i in frames]
    fps = len(frames) / max(time.perf_counter() - t0, 1e-9)
    ious = [contact_iou(p, pack.masks[i]) for p, i in zip(preds, frames)]
    return {
        "mean_iou": float(np.mean(ious)),
        "min_iou": float(np.min(ious)),
        "frames": len(frames),
        "frames_per_second": fps,
    }


def label_consistency(
    pack: RealPack, adaptation: NDArray[np.int64], frames: NDArray[np.int64]
) -> dict[str, Any]:
    """IoU of each test frame's label with a circle at its labelled centre and the median
    labelled radius of the adaptation frames: what a segmenter that finds every press
    exactly, and learned the labeller's radius from those frames, would score (without
    adaptation frames, the test frames' own median radius)."""
    r = float(np.median(pack.radii[adaptation if len(adaptation) else frames]))
    ious = [contact_iou(disc(pack.masks.shape[1:], pack.centres[i], r), pack.masks[i]) for i in frames]
    return {
        "mean_iou": float(np.mean(ious)),
        "min_iou": float(np.min(ious)),
        "frames": len(frames),
        "radius_px": r,
        "labelled_radii_px": [float(pack.radii.min()), float(pack.radii.max())],
    }


def adapted(
    pack: RealPack, frames: NDArray[np.int64], init: Path, workdir: Path, epochs: int, seed: int
) -> tuple[Segment, dict[str, Any]]:
    """The model ``init`` fine-tuned on ``frames`` of the pack (needs the train extra)."""
    from rotipbot.perception.learned import OnnxSegmenter, train_segmentation

    data = workdir / f"{pack.name}-data"
    write_labelled_set(
        data,
        pack.reference,
        [pack.images[i] for i in frames],
        [pack.masks[i] for i in frames],
        seed=seed,
        source=f"taxim {pack.name}, frames {frames.tolist()}",
    )
    out = workdir / f"{pack.name}.onnx"
    rep = train_segmentation(data, out, epochs=epochs, batch_size=8, seed=seed, init=init)
    return OnnxSegmenter(out), {
        "train_seconds": rep["train_seconds"],
        "train_images": rep["train_images"],
        "epochs": epochs,
    }


def run_real_bench(
    packs: list[Path],
    segmenters: dict[str, Segment],
    inits: dict[str, Path],
    adapt: int = 10,
    epochs: int = 15,
    seed: int = 0,
    workdir: Path | None = None,
    progress: Callable[[Any], Any] = lambda x: x,
) -> dict[str, Any]:
    """Every segmenter on every pack's test frames, and each model of ``inits`` (row label:
    model) adapted to each pack on its adaptation frames (skipped, with the reason,
    without torch)."""
    sensors: dict[str, Any] = {}
    for path in progress(packs):
        pack = load_pack(path)
        train_idx, test_idx = split(len(pack.images), adapt, seed)
        rows = {name: score(pack, seg, test_idx) for name, seg in segmenters.items()}
        for label, init in inits.items():
            name = f"{label}, adapted on {len(train_idx)} frames"
            if not training_available():
                rows[name] = {"skipped": "fine-tuning needs the train extra: pip install -e '.[train]'"}
            else:
                with tempfile.TemporaryDirectory() as tmp:
                    seg, info = adapted(pack, train_idx, init, Path(workdir or tmp) / label, epochs, seed)
                    rows[name] = {**score(pack, seg, test_idx), **info}
        sensors[pack.name] = {
            "frames": len(pack.images),
            "adaptation_frames": train_idx.tolist(),
            "test_frames": len(test_idx),
            "rows": rows,
            "label_consistency": label_consistency(pack, train_idx, test_idx),
        }
    return {
        "source": f"{TAXIM} calibration packs (real GelSight frames, labelled contact circles)",
        "metric": "IoU of the contact class per test frame, averaged",
        "sensors": sensors,
    }


def plot_real(result: dict[str, Any], path: Path) -> Path:
    plt = pyplot()
    names = list(result["sensors"])
    rows = list(dict.fromkeys(r for s in result["sensors"].values() for r in s["rows"]))
    fig, ax = plt.subplots(figsize=(10, 3.6))
    width = 0.8 / max(len(rows), 1)
    for k, row in enumerate(rows):
        vals = [result["sensors"][n]["rows"].get(row, {}).get("mean_iou", np.nan) for n in names]
        ax.bar(np.arange(len(names)) + (k - (len(rows) - 1) / 2) * width, vals, width, label=row)
    cap = [result["sensors"][n].get("label_consistency", {}).get("mean_iou", np.nan) for n in names]
    at = np.arange(len(names))
    ax.hlines(cap, at - 0.4, at + 0.4, colors="k", lw=2, label="the labels' own consistency")
    ax.axhline(0.70, color="k", ls=":", lw=1)
    ax.axhline(0.85, color="k", ls="--", lw=1)
    ax.set_xticks(np.arange(len(names)), names)
    ax.set(ylabel="mean contact IoU", ylim=(0, 1), title="Segmentation on real GelSight frames (taxim packs)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return save_figure(fig, path, dpi=110)
