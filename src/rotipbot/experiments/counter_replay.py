"""`rotipbot bench count-replay`: the tactile counter replayed on recorded feedings.

A feed stops when the count reaches the target (and the feed has gone on over the
counter's stop margin), so the sheets grasped are the sheets fed then. On a recording of a
whole feeding (``sim.feed_records``) that moment can be read off for every target at once:
the counter stops exactly at target k when, the frame after that stop, k sheets have been
fed. The learned perception's edges go through the counter for detectors that lose edges,
the oracle's through the strict one, as in the loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rotipbot.experiments.figures import pyplot
from rotipbot.perception.counting import FEED_MERGE_M, HELD_PAST_AXIS, EdgeCounter, feed_counter
from rotipbot.perception.edges import DETECTOR_CONF, check_score

PERCEPTIONS = {"learned": True, "oracle": False}  # name -> the counter re-finds lost edges


def record_code(steer: str, edges: str | None = None) -> dict[str, Any]:
    """What the perceptions in a feeding record compute: the shipped models, another sheet-end
    finder's file (``edges``) and, when the learned perception steers (its counter decides
    when the feed stops), the counter's version."""
    from rotipbot.experiments.system.runner import PERCEPTION_VERSION, file_digest, learned_models_digest

    code: dict[str, Any] = {"models": learned_models_digest()}
    if edges is not None:
        code["edges"] = file_digest(Path(edges))
    if steer == "learned":
        code["perception_version"] = PERCEPTION_VERSION
    return code


def replay(
    frames: Sequence[dict[str, Any]], key: str, counter: EdgeCounter, conf: float | None = None
) -> list[int]:
    """The count after each frame, given the frames' edge positions under ``key``; ``conf``:
    only the edges scored at least this (where the record keeps ``<key>_scores``)."""
    out = []
    for f in frames:
        along = np.asarray(f[key], np.float64)
        if conf is not None and f"{key}_scores" in f:
            along = along[np.asarray(f[f"{key}_scores"], np.float64) >= conf]
        out.append(counter.update(np.column_stack([along, np.zeros(len(along))])))
    return out


def stop_errors(
    frames: Sequence[dict[str, Any]], counts: Sequence[int], target: int, settle: int = 0
) -> list[int | None]:
    """Per target k = 1..target: sheets fed one frame after the feed stopped (``settle``
    frames after the count first reached k: the counter's stop margin), minus k (0: the
    feed stops on the right sheet; None: the count never got there)."""
    fed = [f["fed"] for f in frames]
    out: list[int | None] = []
    for k in range(1, target + 1):
        i = next((i for i, c in enumerate(counts) if c >= k), None)
        out.append(None if i is None else fed[min(i + 1 + settle, len(fed) - 1)] - k)
    return out


RECALL_BINS_M = tuple(np.round(np.arange(-0.012, 0.0121, 0.003), 6))  # along the feed, from the tip's axis


def detector_recall(
    records: Sequence[dict[str, Any]], conf: float | None = None, bins: Sequence[float] = RECALL_BINS_M
) -> dict[str, Any]:
    """Per material, how often the learned perception found the sheet ends the oracle saw,
    by where each end was along the feed: the share of the oracle's ends (between
    consecutive ``bins``, metres from the tip's axis) with a learned edge scored at least
    ``conf`` within the counter's merge radius, and the share of learned edges that lie
    near no oracle end. The counter decides at its line (``HELD_PAST_AXIS``), so a
    detector that loses ends there miscounts however well it does elsewhere."""
    bounds = np.asarray(bins, np.float64)
    out: dict[str, Any] = {}
    for r in records:
        m = out.setdefault(
            r["material"],
            {"found": np.zeros(len(bounds) - 1), "ends": np.zeros(len(bounds) - 1), "false": 0, "learned": 0},
        )
        for f in r["frames"]:
            truth = np.asarray(f["oracle"], np.float64)
            seen = np.asarray(f["learned"], np.float64)
            if conf is not None and "learned_scores" in f:
                seen = seen[np.asarray(f["learned_scores"], np.float64) >= conf]
            k = np.searchsorted(bounds, truth, side="right") - 1
            inside = (k >= 0) & (k < len(bounds) - 1)
            near = np.abs(truth[:, None] - seen[None, :]) < FEED_MERGE_M
            np.add.at(m["ends"], k[inside], 1)
            np.add.at(m["found"], k[inside], near.any(axis=1)[inside])
            m["learned"] += len(seen)
            m["false"] += int((~near.any(axis=0)).sum())
    line = int(np.searchsorted(bounds, HELD_PAST_AXIS, side="right") - 1)
    result: dict[str, Any] = {"bins_m": bounds.tolist(), "line_m": HELD_PAST_AXIS, "materials": {}}
    for mat, m in out.items():
        share = np.divide(m["found"], m["ends"], out=np.full(len(m["ends"]), np.nan), where=m["ends"] > 0)
        result["materials"][mat] = {
            "recall": [None if np.isnan(x) else float(x) for x in share],
            "ends": m["ends"].astype(int).tolist(),
            "recall_at_line": None if np.isnan(share[line]) else float(share[line]),
            "recall_all": float(m["found"].sum() / m["ends"].sum()) if m["ends"].sum() else None,
            "false_share": m["false"] / m["learned"] if m["learned"] else None,
        }
    return result


def run_counter_replay(
    records: Sequence[dict[str, Any]],
    counter: Callable[[float, bool], EdgeCounter] = feed_counter,
    conf: float = DETECTOR_CONF,
) -> dict[str, Any]:
    """``conf``: the score the learned detector's edges must reach (recorded down to
    ``sim.feed_records.SCORE_FLOOR``), so that its threshold is chosen on the recordings."""
    check_score(conf, "conf")
    episodes, by_material = [], {}
    for r in records:
        target = int(r["config"]["target"])
        row: dict[str, Any] = {"material": r["material"], "seed": r["seed"], "fed": r["frames"][-1]["fed"]}
        for name, refind in PERCEPTIONS.items():
            c = counter(float(r["step_m"]), refind)
            counts = replay(r["frames"], name, c, conf)
            settle = math.ceil(c.stop_margin / float(r["step_m"]) - 1e-9)
            err = stop_errors(r["frames"], counts, target, settle)
            row[name] = {"final_count": counts[-1], "stop_errors": err, "exact": sum(e == 0 for e in err)}
            m = by_material.setdefault(r["material"], {p: {"exact": 0, "targets": 0} for p in PERCEPTIONS})
            m[name]["exact"] += row[name]["exact"]
            m[name]["targets"] += target
        episodes.append(row)
    for m in by_material.values():
        for p in m.values():
            p["share"] = p["exact"] / p["targets"]
    return {
        "conf": conf,
        "materials": by_material,
        "episodes": episodes,
        "detector": detector_recall(records, conf),
    }


def plot_counter_replay(result: dict[str, Any], path: Path) -> Path:
    """Per material, the oracle's share of targets stopped on the right sheet and the learned
    perception's at each threshold replayed (``result["replays"]``, one per threshold)."""
    plt = pyplot()
    replays = result["replays"]
    fig, (ax, rax) = plt.subplots(1, 2, figsize=(11 + 0.4 * len(replays), 3.4))
    mats = list(replays[0]["materials"])
    x = np.arange(len(mats))
    bars = [("oracle", replays[0], "oracle")] + [(f"learned >= {r['conf']:g}", r, "learned") for r in replays]
    width = 0.8 / len(bars)
    for k, (label, r, name) in enumerate(bars):
        share = [r["materials"][m][name]["share"] for m in mats]
        ax.bar(x + (k - (len(bars) - 1) / 2) * width, share, width * 0.95, label=label)
    ax.set_xticks(x, mats)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("targets stopped on the right sheet")
    ax.set_title("counter replayed on recorded feedings")
    ax.legend(loc="lower left", fontsize=7)
    det = replays[0]["detector"]
    b = np.asarray(det["bins_m"]) * 1e3
    for mat in mats:
        rec = [np.nan if v is None else v for v in det["materials"][mat]["recall"]]
        rax.plot((b[:-1] + b[1:]) / 2, rec, "o-", label=mat)
    rax.axvline(det["line_m"] * 1e3, color="k", ls="--", lw=0.8, label="the counter's line")
    rax.set_xlabel("sheet end along the feed from the tip's axis (mm)")
    rax.set_ylabel(f"oracle's ends found (learned >= {replays[0]['conf']:g})")
    rax.set_ylim(0, 1.05)
    rax.set_title("where the detector finds the sheet ends")
    rax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
