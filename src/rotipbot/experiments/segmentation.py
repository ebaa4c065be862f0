"""Contact segmentation on the held-out split (paper Appendix A, Table VII), on this CPU."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from rotipbot._atomic import write_json
from rotipbot.experiments.figures import pyplot, save_figure
from rotipbot.perception.learned import OnnxSegmenter, miou
from rotipbot.perception.segmentation import ClassicalSegmenter

PAPER_TABLE_VII = "DeepLabV3+ on an RTX-3090: best 96.92 % mIoU (ResNet-50 @ 256) at 174 Hz"


def _val(data: Path, limit: int | None) -> list[tuple[np.ndarray, np.ndarray]]:
    items = []
    for p in sorted((data / "val" / "images").glob("*.png"))[:limit]:
        items.append((cv2.imread(str(p))[:, :, ::-1].copy(), cv2.imread(str(data / "val" / "masks" / p.name), cv2.IMREAD_GRAYSCALE) > 127))
    return items


def evaluate(name: str, input_size: int | str, segment: Callable[[np.ndarray], np.ndarray], items: list[tuple[np.ndarray, np.ndarray]]) -> dict[str, Any]:
    t0 = time.perf_counter()
    preds = [segment(img) for img, _ in items]
    fps = len(items) / (time.perf_counter() - t0)
    return {"backbone": name, "input_size": input_size, "miou": miou(np.stack(preds), np.stack([m for _, m in items])), "frames_per_second": fps}


def run_segmentation_bench(data: Path, background: np.ndarray, models: list[Path], limit: int | None = None) -> dict[str, Any]:
    """Every segmenter on the held-out split; also on its un-augmented originals, where the
    classical baseline's no-contact frame still matches (augmentation changes the background)."""
    items = _val(data, limit)
    originals = [it for it, p in zip(items, sorted((data / "val" / "images").glob("*.png"))[:limit]) if p.stem.endswith("_00")]
    segmenters = [("classical (background difference)", "640x480", ClassicalSegmenter(background))]
    for m in models:
        seg = OnnxSegmenter(m)
        segmenters.append((f"DeepLabV3+ / {seg.card['encoder']}", seg.input_size, seg))
    rows = []
    for name, size, seg in segmenters:
        row = evaluate(name, size, seg, items)
        row["miou_unaugmented"] = evaluate(name, size, seg, originals)["miou"] if originals else None
        rows.append(row)
    return {"rows": rows, "val_images": len(items), "val_unaugmented": len(originals), "paper": PAPER_TABLE_VII}


def plot_segmentation(result: dict[str, Any], path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for r in result["rows"]:
        ax.scatter(r["frames_per_second"], 100 * r["miou"], s=60)
        ax.annotate(f"{r['backbone']} @ {r['input_size']}", (r["frames_per_second"], 100 * r["miou"]), fontsize=7, xytext=(4, 4), textcoords="offset points")
    ax.axhline(97.0, color="k", ls=":", lw=1)
    ax.axvline(60.0, color="k", ls=":", lw=1)
    ax.set(xlabel="frames / s (2 CPU cores)", ylabel="held-out mIoU (%)", title="Contact segmentation (Table VII on this CPU)")
    return save_figure(fig, path, dpi=110)


def write_segmentation(result: dict[str, Any], out: Path) -> tuple[Path, Path]:
    return write_json(out / "segmentation.json", result), plot_segmentation(result, out / "segmentation.png")
