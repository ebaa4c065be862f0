"""One Markdown report of the system benches beside the paper's numbers."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from rotipbot.experiments.paper import (
    GRASP_REFERENCE,
)
from rotipbot.experiments.system.outcomes import abort_kind
from rotipbot.experiments.trends import paper_trends, trends_markdown

_OUTCOME_HEAD = (
    "exact grasps | closed on more | closed on fewer | count ran ahead of the sheets fed | aborted |"
)


def _outcome_cells(r: dict[str, Any]) -> str:
    """The ``outcomes`` of a row as the table cells under ``_OUTCOME_HEAD``."""
    aborts = "; ".join(f"{n} x {k}" for k, n in r["abort_kinds"].items()) or "-"
    return f"{r['exact']:.2f} | {r['over']} | {r['under']} | {r['counted_ahead']} | {aborts}"


def _count_misses(fed: list[int], counted: list[int], together: list[int] | None = None) -> list[str]:
    """Where the count parted from the truth: sheets fed that were never counted (the tip fed
    on), of them those fed two or more at a time (``together``: one end to any counter), and
    counts without a sheet (phantoms)."""
    behind = sum(max(0, f - c) for f, c in zip(fed, counted))
    ahead = sum(max(0, c - f) for f, c in zip(fed, counted))
    joined = sum(min(max(0, f - c), t) for f, c, t in zip(fed, counted, together or [0] * len(fed)))
    why = f"{behind} sheet(s) fed but not counted"
    if joined:
        why += f", {joined} of them fed two or more at a time"
    return ([why] if behind else []) + ([f"{ahead} count(s) without a sheet"] if ahead else [])


def markdown_report(sections: dict[str, dict[str, Any]], every_trend: bool = False) -> str:
    """``every_trend``: the trends table even where no bench here judges one (``bench all``:
    what was not run is worth seeing); otherwise only for benches that judge some."""
    lines = ["# RoTipBot in simulation: our numbers beside the paper's", ""]
    trends = paper_trends(sections)
    if every_trend or any(t.reproduced is not None for t in trends):
        lines += trends_markdown(trends)
    if "contact" in sections:
        lines += [
            "## Two-finger contact (Table II)",
            "",
            "| method | one-finger SR | two-finger SR | paper (one / two) |",
            "|---|---|---|---|",
        ]
        for m, r in sections["contact"]["methods"].items():
            paper = "-" if r["paper"] is None else f"{r['paper'][0]:.2f} / {r['paper'][1]:.2f}"
            lines.append(f"| {m} | {r['one_finger_sr']:.2f} | {r['two_finger_sr']:.2f} | {paper} |")
        lines.append("")
    if "feeding" in sections:
        lines += [
            "## Continuous adjustment (Table III): s per sheet, ours (paper)",
            "",
            "| variant | pages | s per sheet | sheets fed / counted | aborts |",
            "|---|---|---|---|---|",
        ]
        for m, r in sections["feeding"]["variants"].items():
            for pages, c in r["by_pages"].items():
                paper = sections["feeding"]["paper"].get(m, {}).get(pages, "-")
                lines.append(
                    f"| {m} | {pages} | {c['mean_s']:.2f} +- {c['std_s']:.2f} ({paper}) | {r['fed']} / {r['counted']} | {len(r['aborts'])} |"
                )
        lines.append("")
    if "grasp" in sections:
        lines += [
            "## Against the state of the art (Table IV): SR / PPM, ours (paper)",
            "",
            "| method | stand angle | printer | coated | plastic |",
            "|---|---|---|---|---|",
        ]
        paper = sections["grasp"]["paper"]
        for m, by_mat in sections["grasp"]["methods"].items():
            for tilt in sorted({t for by in by_mat.values() for t in by}, key=int):
                cells = []
                for mat in ("printer", "coated", "plastic"):
                    c = by_mat.get(mat, {}).get(tilt)
                    p = paper.get(GRASP_REFERENCE[m], {}).get(tilt, {}).get(mat)
                    ours = "-" if c is None else f"{c['sr']:.2f} / {c['ppm']:.1f}"
                    cells.append(ours + ("" if p is None else f" ({p['sr']:.2f} / {p['ppm']})"))
                lines.append(f"| {m} | {tilt} | " + " | ".join(cells) + " |")
        lines += ["", "| method | episodes | SR | " + _OUTCOME_HEAD, "|---|---|---|" + "---|" * 5]
        lines += [
            f"| {m} | {t['episodes']} | {t['sr']:.2f} | {_outcome_cells(t)} |"
            for m, t in sections["grasp"]["totals"].items()
        ]
        lines += [
            "",
            "The single-sheet baseline (one page per grasp closure, as FlipBot and Flex&Flip are limited to) runs in our cell; "
            "beside it in brackets FlipBot's numbers as the paper reports them. Flex&Flip (reported): "
            + "; ".join(
                f"{t} deg " + ", ".join(f"{mat} {v['sr']:.2f} / {v['ppm']}" for mat, v in by.items())
                for t, by in sorted(paper["Flex&Flip (reported)"].items(), key=lambda kv: int(kv[0]))
            ),
            "",
        ]
    if "fabrics" in sections:
        lines += [
            "## Fabrics and failure cases (Sec. V-D-3)",
            "",
            "| material | single-layer SR | multi-layer SR | aborts |",
            "|---|---|---|---|",
        ]
        for m, by in sections["fabrics"]["materials"].items():
            ab = Counter(a["reason"] for c in by.values() for a in c["aborts"])
            lines.append(
                f"| {m} | {by.get('single', {}).get('sr', float('nan')):.2f} | "
                f"{by.get('multi', {}).get('sr', float('nan')):.2f} | "
                f"{'; '.join(f'{n} x {r}' for r, n in ab.most_common()) or '-'} |"
            )
        lines += ["", f"paper: {sections['fabrics']['paper']}", ""]
    if "perception" in sections:
        lines += [
            "## Learned perception in the loop: SR / exact grasps / PPM",
            "",
            "| perception | printer | coated | plastic |",
            "|---|---|---|---|",
        ]
        for m, by in sections["perception"]["perception"].items():
            lines.append(
                f"| {m} | "
                + " | ".join(
                    "-"
                    if mat not in by
                    else f"{by[mat]['sr']:.2f} / {by[mat]['exact']:.2f} / {by[mat]['ppm']:.1f}"
                    for mat in ("printer", "coated", "plastic")
                )
                + " |"
            )
        lines += [
            "",
            f"target {sections['perception']['target']} sheets per episode; not in the paper (its perception is the real sensor's).",
            "",
            "| perception | material | sheets fed (truth) | counted | grasped | why it missed | wall s per robot s | press: wrist - true (N) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for m, by in sections["perception"]["perception"].items():
            for mat, c in by.items():
                why = (
                    "; ".join(
                        [f"{n} x {k}" for k, n in Counter(abort_kind(a) for a in c["aborts"]).items()]
                        + _count_misses(c["fed"], c["counted"], c.get("together"))
                    )
                    or "-"
                )
                err = c["press_error_N"]
                press = (
                    f"{np.mean(err):+.2f} +- {np.std(err):.2f} (max {np.max(np.abs(err)):.2f})"
                    if err
                    else "-"
                )
                lines.append(
                    f"| {m} | {mat} | {c['fed']} | {c['counted']} | {c['grasped']} | {why} | {c['wall_per_robot_s']:.1f} | {press} |"
                )
        lines.append("")
        cost = sections["perception"].get("cost")
        if cost:
            lines += [
                "Per pair of frames (both tips), median over a simulated feeding:",
                "",
                "| stage | ms |",
                "|---|---|",
            ]
            lines += [f"| {k} | {v:.1f} |" for k, v in cost["median_ms"].items()]
            lines += [
                "| learned perception (segment + detect + count), both tips side by side as the episode "
                f"runs it | {cost['perception_ms']:.1f} (budget {cost['budget_ms']:.1f} at 30 Hz) |",
                f"| with the simulated sensor's rendering | {cost['with_render_ms']:.1f} |",
            ]
            if "stream_ms" in cost:  # the same frames as a real sensor delivers them
                lines += [
                    f"| on a 30 Hz stream of the same frames: {k} | {v:.1f} |"
                    for k, v in cost["stream_ms"].items()
                ]
                lines.append(
                    f"| on a 30 Hz stream: learned perception, side by side | {cost['stream_perception_ms']:.1f} (budget {cost['budget_ms']:.1f}) |"
                )
            lines.append("")
    if "ablation" in sections:
        lines += [
            "## Ablation (Table VI)",
            "",
            "| variant | SR | paper SR | episodes | " + _OUTCOME_HEAD,
            "|---|---|---|---|" + "---|" * 5,
        ]
        for m, r in sections["ablation"]["variants"].items():
            paper = "-" if r["paper_sr"] is None else r["paper_sr"]
            lines.append(f"| {m} | {r['sr']:.2f} | {paper} | {r['episodes']} | {_outcome_cells(r)} |")
        lines.append("")
    timed = {n: r for n, r in sections.items() if "wall_s" in r}
    if timed:  # what the numbers cost, also when they were resumed from stored episodes
        lines += ["## Episode time", "", "| bench | episodes | episode wall time (s) |", "|---|---|---|"]
        lines += [
            f"| {n} | {r['episodes_stored']} of {r['episodes_total']} | {r['wall_s']:.0f} |"
            for n, r in timed.items()
        ]
        if len(timed) > 1:
            lines.append(
                f"| all | {sum(r['episodes_stored'] for r in timed.values())} of "
                f"{sum(r['episodes_total'] for r in timed.values())} | "
                f"{sum(r['wall_s'] for r in timed.values()):.0f} |"
            )
        lines.append("")
    made = {n: r for n, r in sections.items() if "environment" in r}
    if made:
        lines += [
            "## Produced with",
            "",
            "| bench | perception | episodes ran on | episodes ran | summary: commit | rotipbot | MuJoCo "
            "| onnxruntime | machine | time |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for n, r in made.items():
            e, v = r["environment"], r["environment"]["versions"]
            ran = r.get("episodes_run") or {}
            span = " to ".join(dict.fromkeys(t for t in (ran.get("first"), ran.get("last")) if t)) or "-"
            how = str(r.get("perception_mode", "-"))
            if r.get("edges"):
                how += f"; sheet ends: {Path(r['edges']).name}"
            if r.get("edge_conf") is not None:
                how += f"; detector threshold {r['edge_conf']:g}"
            if r.get("timestep"):
                how += "; physics step " + " / ".join(f"{t * 1e3:g}" for t in r["timestep"]) + " ms"
            if r.get("only_materials"):
                how += f"; only {r['only_materials']}"
            on = ", ".join(ran.get("commits", [])) or "-"
            if ran.get("results_versions"):
                on += " (results version " + ", ".join(map(str, ran["results_versions"])) + ")"
            if ran.get("earlier_perception"):
                on += " (learned episodes on " + "; ".join(ran["earlier_perception"]) + ")"
            lines.append(
                f"| {n} | {how} | {on} | "
                f"{span} | {e['commit']} | {v['rotipbot']} | {v['mujoco']} | {v['onnxruntime']} | "
                f"{e['machine']}{', ' + e['cpu'] if e.get('cpu') else ''} | {e['time']} |"
            )
        lines.append("")
    return "\n".join(lines) + "\n"
