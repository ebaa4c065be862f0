"""The paper's trends, each judged on our bench results: reproduced, not reproduced, or not run.

A simulator that reproduces every success but none of the failures cannot tell a better
strategy from a worse one, so the report states for each trend whether the benches show it.
The thresholds are the ones the simulator is held to (a trend, not the paper's exact value).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rotipbot.experiments.paper import PAPER_MAX_FORCE_N, PAPER_TABLE_IV, PAPER_TABLE_VI

RATIO_TOLERANCE = 0.30  # corner case 2 / centre within 30 % of the paper's
ABLATION_GAP = 0.25  # S and TAS at least this far below RoTipBot
NO_CA_GROWTH = 1.5  # s per sheet, pages 4-6 over pages 1-3, without CA
CA_DRIFT = 0.20  # with CA, pages 4-6 within 20 % of pages 1-3
NO_CA_MAX_FED = 7  # or: without CA no episode feeds more than ~6 sheets
COATED_FLOOR = 0.85


@dataclass(frozen=True)
class Trend:
    bench: str
    claim: str
    ours: str
    paper: str
    reproduced: bool | None  # None: the bench was not in this run


def _squeeze(s: dict[str, Any] | None) -> list[Trend]:
    order = " > ".join(("centre", "edge", "corner_edge", "corner"))
    ratio_paper = PAPER_MAX_FORCE_N["corner"] / PAPER_MAX_FORCE_N["centre"]
    paper_peaks = " / ".join(
        f"{PAPER_MAX_FORCE_N[k]:.3f}" for k in ("centre", "edge", "corner_edge", "corner")
    )
    fed_claim = "Fig. 8: sheets fed in 5 s, most along the corner's bisector, fewest at the centre"
    fed_paper = "one page at the centre and edge, several at the corners"
    if s is None:
        return [
            Trend("squeeze", f"peak force {order}", "-", paper_peaks, None),
            Trend("squeeze", f"mean force {order}", "-", "-", None),
            Trend("squeeze", "corner case 2 / centre peak ratio", "-", f"{ratio_paper:.2f}", None),
            Trend("squeeze", fed_claim, "-", fed_paper, None),
        ]
    fed = s["sheets_fed"]
    peaks, means = s["max_force_n"], s["mean_force_n"]
    model = "3-D sheet" if s.get("sheet") == "3d" else "strip"
    ratio = peaks["corner"] / peaks["centre"]
    return [
        Trend(
            "squeeze",
            f"peak force {order}",
            " / ".join(f"{peaks[k]:.2f}" for k in peaks) + f" N ({model})",
            paper_peaks + " N",
            bool(s["ordering_reproduced"]),
        ),
        Trend(
            "squeeze",
            f"mean force {order}",
            " / ".join(f"{means[k]:.2f}" for k in means) + f" N ({model})",
            "(peaks only)",
            bool(s["mean_ordering_reproduced"]),
        ),
        Trend(
            "squeeze",
            f"corner case 2 / centre peak ratio within {RATIO_TOLERANCE:.0%} of the paper's",
            f"{ratio:.2f}",
            f"{ratio_paper:.2f}",
            bool(abs(ratio / ratio_paper - 1.0) <= RATIO_TOLERANCE),
        ),
        Trend(
            "squeeze",
            fed_claim,
            " / ".join(str(fed[k]) for k in ("centre", "edge", "corner_edge", "corner")),
            fed_paper,
            bool(fed["corner"] == max(fed.values()) and fed["centre"] == min(fed.values())),
        ),
    ]


def _ablation(a: dict[str, Any] | None) -> list[Trend]:
    names = ("RoTipBot", "TAS (no CA)", "S (no TA, no CA)", "rigid tips")
    paper = " / ".join(f"{PAPER_TABLE_VI[n]:.3f}" for n in names)
    claims = (
        "RoTipBot SR >= 0.90",
        f"S and TAS at least {ABLATION_GAP:.2f} below RoTipBot",
        "rigid tips SR 0",
    )
    if a is None:
        return [Trend("ablation", c, "-", paper, None) for c in claims]
    sr = {n: a["variants"][n]["sr"] for n in names if n in a["variants"]}
    ours = " / ".join(f"{sr[n]:.2f}" if n in sr else "-" for n in names)
    full = len(sr) == len(names)
    top = sr.get("RoTipBot", float("nan"))
    return [
        Trend("ablation", claims[0], ours, paper, bool(top >= 0.90) if "RoTipBot" in sr else None),
        Trend(
            "ablation",
            claims[1],
            ours,
            paper,
            bool(max(sr["TAS (no CA)"], sr["S (no TA, no CA)"]) <= top - ABLATION_GAP) if full else None,
        ),
        Trend("ablation", claims[2], ours, paper, bool(sr["rigid tips"] == 0.0) if full else None),
    ]


def _pages(v: dict[str, Any], pages: str) -> float:
    return float(v["by_pages"].get(pages, {}).get("mean_s", float("nan")))


def _feeding(f: dict[str, Any] | None) -> list[Trend]:
    claims = (
        f"w/o CA: s per sheet grows >= {NO_CA_GROWTH - 1:.0%} from pages 1-3 to 4-6, or feeding fails beyond ~6 sheets",
        f"w/ CA: pages 4-6 within {CA_DRIFT:.0%} of pages 1-3",
    )
    paper = ("1.14 -> 1.78 s, none fed beyond 6", "0.98 -> 0.83 s")
    if f is None:
        return [Trend("feeding", c, "-", p, None) for c, p in zip(claims, paper)]
    out = []
    no, ca = f["variants"].get("w/o CA"), f["variants"].get("w/ CA")
    if no is None:
        out.append(Trend("feeding", claims[0], "-", paper[0], None))
    else:
        a, b = _pages(no, "1-3"), _pages(no, "4-6")
        fed = max(no["fed"], default=0)
        grows = bool(np.isfinite(a) and np.isfinite(b) and b >= NO_CA_GROWTH * a)
        out.append(
            Trend(
                "feeding",
                claims[0],
                f"{a:.2f} -> {b:.2f} s, at most {fed} fed",
                paper[0],
                grows or fed <= NO_CA_MAX_FED,
            )
        )
    if ca is None:
        out.append(Trend("feeding", claims[1], "-", paper[1], None))
    else:
        a, b = _pages(ca, "1-3"), _pages(ca, "4-6")
        out.append(
            Trend(
                "feeding",
                claims[1],
                f"{a:.2f} -> {b:.2f} s",
                paper[1],
                bool(np.isfinite(a) and np.isfinite(b) and abs(b / a - 1.0) <= CA_DRIFT),
            )
        )
    return out


def _grasp(g: dict[str, Any] | None) -> list[Trend]:
    mats = ("printer", "coated", "plastic")
    claim = f"coated paper the hardest material for RoTipBot, SR >= {COATED_FLOOR}"
    ref = PAPER_TABLE_IV["RoTipBot"]
    paper = " / ".join(f"{np.mean([ref[t][m]['sr'] for t in ref]):.3f}" for m in mats)
    if g is None or "RoTipBot" not in g["methods"]:
        return [Trend("grasp", claim, "-", paper, None)]
    by = g["methods"]["RoTipBot"]
    sr = {m: float(np.mean([c["sr"] for c in by[m].values()])) for m in mats if m in by}
    if len(sr) < len(mats):
        return [Trend("grasp", claim, "-", paper, None)]
    hardest = sr["coated"] < min(sr["printer"], sr["plastic"])
    return [
        Trend(
            "grasp",
            claim,
            " / ".join(f"{sr[m]:.2f}" for m in mats),
            paper,
            bool(hardest and sr["coated"] >= COATED_FLOOR),
        )
    ]


def paper_trends(sections: dict[str, dict[str, Any]]) -> list[Trend]:
    """Every trend, judged on whichever bench results ``sections`` holds."""
    return [
        *_squeeze(sections.get("squeeze")),
        *_ablation(sections.get("ablation")),
        *_feeding(sections.get("feeding")),
        *_grasp(sections.get("grasp")),
    ]


def trends_markdown(trends: list[Trend]) -> list[str]:
    verdict = {True: "reproduced", False: "**not reproduced**", None: "not run"}
    lines = [
        "## The paper's trends",
        "",
        "| bench | trend | ours | paper | |",
        "|---|---|---|---|---|",
    ]
    lines += [f"| {t.bench} | {t.claim} | {t.ours} | {t.paper} | {verdict[t.reproduced]} |" for t in trends]
    return [*lines, ""]
