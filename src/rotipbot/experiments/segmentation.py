"""Contact segmentation on the held-out split (paper Appendix A, Table VII), on this CPU."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from rotipbot.experiments.figures import pyplot, save_figure
from rotipbot.experiments.paper import PAPER_TABLE_VII
from rotipbot.experiments.provenance import host, write_result
from rotipbot.perception.learned import OnnxSegmenter, miou, read_split
from rotipbot.perception.segmentation import ClassicalSegmenter, OtsuBlobSegmenter


def _val(data: Path, limit: int | None) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    return [(img, ref, m) for _name, img, ref, m in read_split(data / "val", True, limit)]


def evaluate(
    name: str,
    segment: Callable[[np.ndarray, np.ndarray], np.ndarray],
    items: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
) -> dict[str, Any]:
    t0 = time.perf_counter()
    preds = [segment(img, ref) for img, ref, _ in items]
    fps = len(items) / (time.perf_counter() - t0)
    return {
        "segmenter": name,
        "miou": miou(np.stack(preds), np.stack([m for _, _, m in items])),
        "frames_per_second": fps,
    }


def run_segmentation_bench(
    data: Path, models: list[tuple[str, OnnxSegmenter]], limit: int | None = None
) -> dict[str, Any]:
    """Every (label, segmenter), and the two classical baselines, on the held-out split (each
    image with its sensor's no-contact frame, augmented alike)."""
    machine = host()  # before the timing, on the idle cores
    items = _val(data, limit)
    segmenters: list[tuple[str, Any]] = [
        ("classical (background difference)", ClassicalSegmenter()),
        ("Otsu (blurred difference, Otsu threshold, largest blob)", OtsuBlobSegmenter()),
        *models,
    ]
    rows = [evaluate(name, seg, items) for name, seg in segmenters]
    return {
        "rows": rows,
        "val_images": len(items),
        "data": str(data),
        "paper": PAPER_TABLE_VII,
        "host": machine,
    }


def plot_segmentation(result: dict[str, Any], path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for r in result["rows"]:
        ax.scatter(r["frames_per_second"], 100 * r["miou"], s=60)
        ax.annotate(
            r["segmenter"],
            (r["frames_per_second"], 100 * r["miou"]),
            fontsize=7,
            xytext=(4, 4),
            textcoords="offset points",
        )
    ax.axhline(97.0, color="k", ls=":", lw=1)
    ax.axvline(60.0, color="k", ls=":", lw=1)
    ax.set(
        xlabel="frames / s (2 CPU cores)",
        ylabel="held-out mIoU (%)",
        title="Contact segmentation (Table VII on this CPU)",
    )
    return save_figure(fig, path, dpi=110)


def write_segmentation(result: dict[str, Any], out: Path) -> tuple[Path, Path]:
    return write_result(out / "segmentation.json", result), plot_segmentation(
        result, out / "segmentation.png"
    )
