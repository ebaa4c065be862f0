"""Edge detection (paper Table V) and tactile counting (Sec. V-C-2) on rendered feeding,
and sheet ends per frame of simulated feedings.

The first two render their own held-out sequences from a seed that no dataset is written
with, so they measure the shipped detector on frames it has never seen; the third scores
on a ``rotipbot data feeding`` set's validation split (episodes no model trained on).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from rotipbot.exceptions import RotipbotError
from rotipbot.experiments.figures import pyplot, save_figure
from rotipbot.experiments.paper import PAPER_COUNTING, PAPER_SPEED_DEG_S, PAPER_TABLE_V
from rotipbot.perception.counting import along_feed, feed_counter, feed_direction_C
from rotipbot.perception.edges import CLASSES, Detection, OnnxEdgeDetector, edge_centres
from rotipbot.perception.learned import read_split
from rotipbot.sensor.model import RoTipModel
from rotipbot.tactile.datasets import (
    EdgeSequence,
    EdgeSetConfig,
    edge_sequence,
    feeding_sequence,
)
from rotipbot.tactile.optics import Optics
from rotipbot.tactile.render import Box, TactileRenderer

Progress = Callable[[Iterable[Any]], Iterable[Any]]
MATERIALS = ("printer", "coated", "plastic")
IOU_THRESHOLDS = np.linspace(0.5, 0.95, 10)


def iou_matrix(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """IoU of every box in ``a`` (N x 4, x1 y1 x2 y2) with every box in ``b`` (M x 4)."""
    if not len(a) or not len(b):
        return np.zeros((len(a), len(b)))
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 2], b[None, :, 2])
    y2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area = lambda z: (z[:, 2] - z[:, 0]) * (z[:, 3] - z[:, 1])
    return inter / (area(a)[:, None] + area(b)[None, :] - inter)


def average_precision(recall: NDArray[np.float64], precision: NDArray[np.float64]) -> float:
    """COCO's 101-point interpolated AP: at each recall level, the best precision reached at
    that recall or beyond (0 where it is never reached)."""
    if not len(recall):
        return 0.0
    envelope = np.maximum.accumulate(precision[::-1])[::-1]
    idx = np.searchsorted(recall, np.linspace(0, 1, 101), side="left")
    return float(np.mean(np.where(idx < len(recall), envelope[np.minimum(idx, len(recall) - 1)], 0.0)))


def detection_scores(frames: list[tuple[list[Detection], tuple[Box, ...]]], conf: float) -> dict[str, Any]:
    """recall (at ``conf``, IoU 0.5), AP50 and AP50-95, each averaged over the classes present
    (and, under ``classes``, for each)."""
    per_class: dict[str, list[float]] = {"recall": [], "ap50": [], "ap50_95": []}
    names: list[str] = []
    for c, name in enumerate(CLASSES):
        n_truth = sum(sum(b.label == name for b in boxes) for _, boxes in frames)
        if n_truth == 0:
            continue
        aps, recall_at_conf = [], 0.0
        for thr in IOU_THRESHOLDS:
            scores, hits = [], []
            for dets, boxes in frames:
                d = [x for x in dets if x.cls == c]
                t = np.array([[b.x0, b.y0, b.x1, b.y1] for b in boxes if b.label == name], float).reshape(
                    -1, 4
                )
                iou = iou_matrix(np.array([x.box for x in d]).reshape(-1, 4), t)
                taken = np.zeros(len(t), bool)
                for i, x in enumerate(d):  # detections arrive sorted by score
                    j = int(np.argmax(np.where(taken, -1, iou[i]))) if len(t) else -1
                    hit = j >= 0 and not taken[j] and iou[i, j] >= thr
                    if hit:
                        taken[j] = True
                    scores.append(x.score)
                    hits.append(hit)
            order = np.argsort(-np.array(scores), kind="stable")
            tp = np.cumsum(np.array(hits, float)[order]) if hits else np.zeros(0)
            rec = tp / n_truth
            prec = tp / np.arange(1, len(tp) + 1)
            aps.append(average_precision(rec, prec))
            if thr == 0.5:
                above = np.array(scores)[order] >= conf if scores else np.zeros(0, bool)
                recall_at_conf = float(rec[above][-1]) if above.any() else 0.0
        per_class["recall"].append(recall_at_conf)
        per_class["ap50"].append(aps[0])
        per_class["ap50_95"].append(float(np.mean(aps)))
        names.append(f"{name} ({n_truth})")
    out: dict[str, Any] = {k: float(np.mean(v)) for k, v in per_class.items()}
    out["classes"] = {n: {k: per_class[k][i] for k in per_class} for i, n in enumerate(names)}
    return out


def boundary_scores(frames: list[tuple[list[Detection], tuple[Box, ...]]], conf: float) -> dict[str, float]:
    """The scores with edges and corners as one class, "sheet boundary" (the paper's Table V
    reports one class); a box of either kind may match a true box of either kind."""
    merged = [
        ([replace(d, cls=0) for d in dets], tuple(replace(b, label=CLASSES[0]) for b in boxes))
        for dets, boxes in frames
    ]
    s = detection_scores(merged, conf)
    return {k: s[k] for k in ("recall", "ap50", "ap50_95")}


def run_edges_bench(
    model: RoTipModel,
    optics: Optics,
    detector: OnnxEdgeDetector,
    sequences: int = 8,
    frames: int = 12,
    speeds: tuple[float, ...] = (90.0, 180.0, 270.0),
    seed: int = 1000,
    straight_fraction: float = EdgeSetConfig.straight_fraction,
    progress: Progress = lambda x: x,
) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    renderer = TactileRenderer(model, optics)
    rows: dict[str, Any] = {}
    jobs = [(m, s, q) for m in MATERIALS for s in speeds for q in range(sequences)]
    collected: dict[str, list] = {m: [] for m in MATERIALS}
    for material, speed, _ in progress(jobs):
        seq = edge_sequence(model, renderer, material, speed, frames, rng, straight_fraction)
        collected[material] += [
            (detector(img, conf=0.001), boxes) for img, boxes in zip(seq.images, seq.boxes)
        ]
    for material in MATERIALS:
        frames_m = collected[material]
        rows[material] = {
            **detection_scores(frames_m, detector.conf),
            "boundary": boundary_scores(frames_m, detector.conf),
            "frames": len(frames_m),
            "boxes": sum(len(b) for _, b in frames_m),
            "paper": PAPER_TABLE_V[material],
        }
    return {
        "materials": rows,
        "detector": detector.card,
        "conf": detector.conf,
        "speeds_deg_s": list(speeds),
        "seed": seed,
        "straight_fraction": straight_fraction,
    }


def count_sequence(model: RoTipModel, seq: EdgeSequence, centres: list[NDArray[np.float64]]) -> int:
    """Run the Sec. IV-C counter over one feeding sequence, given each frame's detected edge
    centres (pixels); the motor angle of each frame is known.

    Tracking runs on the position along the feed only: the boxes of one sheet's boundary
    (the two sides of a corner) lie at one feed position, another sheet's elsewhere.
    """
    counter = feed_counter(step=seq.feed_per_frame)
    for c, spin in zip(centres, seq.spins):
        counter.update(along_feed(model, c, feed_direction_C(seq.normal_C, spin)))
    return counter.count


def run_counting_bench(
    model: RoTipModel,
    optics: Optics,
    find: Callable[[NDArray[np.uint8]], NDArray[np.float64]],
    sequences: int = 10,
    speeds: tuple[float, ...] = (90.0, 180.0, 270.0),
    seed: int = 2000,
    progress: Progress = lambda x: x,
) -> dict[str, Any]:
    """Complete feedings of 1-4 sheets; accuracy = share of sequences counted exactly, and
    per sheet 1 - |counted - fed| / fed as the paper's SR. ``find``: a frame's sheet-end
    centres (pixels), as the perception in the loop gives them."""
    rng = np.random.default_rng(seed)
    renderer = TactileRenderer(model, optics)
    jobs = [(m, s, q) for m in MATERIALS for s in speeds for q in range(sequences)]
    res: dict[str, dict[str, list]] = {m: {str(int(s)): [] for s in speeds} for m in MATERIALS}
    for material, speed, _ in progress(jobs):
        n = int(rng.integers(1, 5))
        seq = feeding_sequence(model, renderer, material, speed, n, rng)
        res[material][str(int(speed))].append(
            (n, count_sequence(model, seq, [find(img) for img in seq.images]))
        )
    out: dict[str, Any] = {}
    for material, by_speed in res.items():
        out[material] = {}
        for speed, pairs in by_speed.items():
            fed = np.array([p[0] for p in pairs])
            got = np.array([p[1] for p in pairs])
            out[material][speed] = {
                "accuracy": float(np.mean(fed == got)),
                "sheet_accuracy": float(np.mean(1 - np.abs(got - fed) / fed)),
                "sequences": len(pairs),
                "sheets": int(fed.sum()),
                "over_counted": int(np.sum(got > fed)),
                "under_counted": int(np.sum(got < fed)),
            }
    return {
        "materials": out,
        "speeds_deg_s": list(speeds),
        "paper_speed_deg_s": PAPER_SPEED_DEG_S,
        "paper": PAPER_COUNTING,
        "seed": seed,
    }


def plot_counting(result: dict[str, Any], path: Any) -> Any:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    speeds = [str(int(s)) for s in result["speeds_deg_s"]]
    x = np.arange(len(speeds))
    for i, (material, by_speed) in enumerate(result["materials"].items()):
        ax.bar(x + (i - 1) * 0.27, [100 * by_speed[s]["accuracy"] for s in speeds], 0.27, label=material)
        ax.scatter(
            [-0.27 + 0.27 * i - 0.0], [100 * result["paper"][material]], marker="x", color="k", zorder=3
        )
    ax.axhline(98, color="k", ls=":", lw=1)
    ax.set_xticks(x, [f"{s} deg/s" for s in speeds])
    ax.set(
        ylabel="sequences counted exactly (%)",
        ylim=(0, 105),
        title="Tactile counting (x: paper, at 90 deg/s)",
    )
    ax.legend(fontsize=8, loc="lower left")
    return save_figure(fig, path, dpi=110)


def plot_edges(result: dict[str, Any], path: Any) -> Any:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    keys = ("recall", "ap50", "ap50_95")
    x = np.arange(len(keys))
    for i, (material, row) in enumerate(result["materials"].items()):
        ax.bar(x + (i - 1) * 0.27, [row[k] for k in keys], 0.27, label=material)
        ax.scatter(x + (i - 1) * 0.27, [row["paper"][k] for k in keys], marker="x", color="k", zorder=3)
    ax.set_xticks(x, keys)
    ax.set(ylim=(0, 1.05), title="Edge detection (Table V; x: paper)")
    ax.legend(fontsize=8)
    return save_figure(fig, path, dpi=110)


EdgeFinder = Callable[[NDArray[np.uint8], NDArray[np.uint8]], NDArray[np.float64]]
MATCH_PX = 20.0  # px (about 1.1 mm on the membrane): a found end this close to a true one is that end


def match_centres(found: NDArray[np.float64], truth: NDArray[np.float64], radius: float = MATCH_PX) -> int:
    """How many true sheet ends have a found one within ``radius`` (each found one used once)."""
    used: set[int] = set()
    hits = 0
    for t in truth:
        d = np.linalg.norm(found - t, axis=1) if len(found) else np.zeros(0)
        for j in np.argsort(d):
            if d[j] > radius:
                break
            if int(j) not in used:
                used.add(int(j))
                hits += 1
                break
    return hits


def run_sheet_end_bench(
    data: Path, finders: dict[str, EdgeFinder], limit: int | None = None, progress: Progress = lambda x: x
) -> dict[str, Any]:
    """Per frame of the held-out simulated feedings (``rotipbot data feeding``): recall and
    precision of each finder's sheet-end centres against those of the sheets' geometry
    (the ``edges/`` label, one centre per connected stretch), per material; and the time
    per frame on this CPU."""
    items = list(read_split(data / "val", True, limit))
    truth = {}
    for name, _img, _ref, m in items:
        e = cv2.imread(str(data / "val" / "edges" / name), cv2.IMREAD_GRAYSCALE)
        if e is None:
            raise RotipbotError(
                f"{data / 'val'}: {name} has no edges/ label: write it with `rotipbot data feeding`"
            )
        truth[name] = edge_centres((e > 127).astype(np.float32), m, 0.5, min_pixels=30)
    rows: dict[str, Any] = {}
    for label, find in progress(list(finders.items())):
        per: dict[str, list[int]] = {}
        t0 = time.perf_counter()
        for name, img, ref, _m in items:
            c = find(img, ref)
            acc = per.setdefault(name.split("_")[0], [0, 0, 0])
            acc[0] += match_centres(c, truth[name])
            acc[1] += len(truth[name])
            acc[2] += len(c)
        ms = 1e3 * (time.perf_counter() - t0) / max(1, len(items))
        rows[label] = {
            "ms_per_frame": ms,
            "materials": {
                m: {"recall": h / max(1, n), "precision": min(h, f) / max(1, f), "ends": n, "found": f}
                for m, (h, n, f) in sorted(per.items())
            },
        }
        tot = np.sum([v for v in per.values()], axis=0)
        rows[label]["all"] = {
            "recall": tot[0] / max(1, tot[1]),
            "precision": min(tot[0], tot[2]) / max(1, tot[2]),
        }
    return {"frames": len(items), "data": str(data), "match_px": MATCH_PX, "finders": rows}


def plot_sheet_ends(result: dict[str, Any], path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, r in result["finders"].items():
        ax.scatter(r["all"]["recall"], r["all"]["precision"], s=60)
        ax.annotate(
            f"{label} ({r['ms_per_frame']:.0f} ms)",
            (r["all"]["recall"], r["all"]["precision"]),
            fontsize=7,
            xytext=(4, 4),
            textcoords="offset points",
        )
    ax.set(
        xlim=(0, 1),
        ylim=(0, 1),
        xlabel="recall (per frame)",
        ylabel="precision",
        title=f"Sheet ends on {result['frames']} held-out feeding frames",
    )
    return save_figure(fig, path, dpi=110)
