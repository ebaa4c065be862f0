"""Why an SR is below 1, counted the same way in every bench."""

from __future__ import annotations

import re
from collections import Counter
from typing import Any

import numpy as np


def mean_or_nan(xs: list[float]) -> float:
    return float(np.mean(xs)) if xs else float("nan")


def fed_together(fed_at_s: list[float], within_s: float) -> int:
    """Sheets fed past the active tip within ``within_s`` of the sheet before or after: their
    ends arrive closer than a counter can tell apart (two sheets dragged as one), so a miss
    there is the feed's, not the perception's. Both sheets of a pair count."""
    gaps = np.diff(np.asarray(fed_at_s, np.float64)) < within_s
    return int(np.sum(np.r_[gaps, False] | np.r_[False, gaps]))


def abort_kind(aborted: dict[str, str]) -> str:
    """An abort's reason with its numbers left out, so that like aborts are counted together."""
    return re.sub(r"\d+(\.\d+)?", "#", aborted["reason"])


def outcomes(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Why an SR is below 1: the share of exact grasps; the finished episodes that closed on
    more or fewer sheets than the target, and those whose count ran ahead of the sheets the
    simulator had fed (a sheet counted twice); the aborts by kind of reason."""
    done = [r for r in results if not r["aborted"]]
    return {
        "exact": mean_or_nan([float(r["grasped"] == r["target"]) for r in results]),
        "over": sum(r["grasped"] > r["target"] for r in done),
        "under": sum(r["grasped"] < r["target"] for r in done),
        "counted_ahead": sum(r["counted"] > r["grasped"] for r in done),
        "abort_kinds": dict(Counter(abort_kind(r["aborted"]) for r in results if r["aborted"]).most_common()),
    }
