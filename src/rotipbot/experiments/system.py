"""The paper's system experiments (Tables II, III, IV, VI) as simulated episodes.

Episodes are independent, seeded and stored one JSON file each under ``DIR/episodes``:
a bench run again skips what is already there (an interrupted bench resumes), and
``workers > 1`` spreads episodes over local processes with identical results. Every job
list runs repetition by repetition (all cells of seed 0, then of seed 1, ...), so a bench
stopped early leaves every cell of its table with about the same number of episodes.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import time
import warnings
from collections import Counter
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from rotipbot._atomic import write_json
from rotipbot.control.baselines import CONTACT_METHODS
from rotipbot.control.episode import Strategy
from rotipbot.exceptions import RotipbotError
from rotipbot.experiments.figures import bar_figure, grouped_bars, pyplot, save_figure
from rotipbot.experiments.provenance import environment
from rotipbot.perception.edges import shipped_detector
from rotipbot.perception.learned import shipped_model
from rotipbot.sim.episode import (
    DEFAULT_PERCEPTION,
    PERCEPTIONS,
    EpisodeConfig,
    run_contact_trial,
    run_sim_episode,
)

Progress = Callable[[Iterable[Any]], Iterable[Any]]

PAPER_TABLE_II = {
    "vision": (0.5, 0.3),
    "vision+force (WA)": (1.0, 0.5),
    "vision+force": (1.0, 0.55),
    "vision+force+tactile": (1.0, 1.0),
}
# Table IV, (SR, PPM) by approach, stand angle and material; FlipBot and Flex&Flip as the
# paper copies them from the FlipBot paper
_T4 = {
    "Flex&Flip (reported)": {
        60: ((0.60, 3.10), (0.57, 2.95), (0.43, 2.59)),
        30: ((0.69, 3.57), (0.73, 3.77), (0.43, 2.22)),
        0: ((0.71, 3.65), (0.80, 4.11), (0.51, 2.61)),
    },
    "FlipBot (reported)": {
        60: ((0.83, 4.28), (0.81, 4.18), (0.68, 3.52)),
        30: ((0.91, 4.68), (0.91, 4.70), (0.67, 3.46)),
        0: ((0.92, 4.75), (0.95, 4.91), (0.75, 3.88)),
    },
    "RoTipBot (w/o counting)": {
        60: ((0.90, 12.3), (0.87, 10.9), (0.94, 11.3)),
        30: ((0.92, 11.7), (0.89, 11.2), (0.93, 11.5)),
        0: ((0.92, 12.1), (0.90, 11.5), (0.94, 11.8)),
    },
    "RoTipBot": {
        60: ((0.95, 11.0), (0.91, 9.9), (0.97, 10.9)),
        30: ((0.95, 10.5), (0.92, 10.7), (0.98, 10.4)),
        0: ((0.96, 11.2), (0.93, 10.2), (0.97, 10.7)),
    },
}
PAPER_TABLE_IV = {
    m: {
        str(t): {mat: {"sr": v[0], "ppm": v[1]} for mat, v in zip(("printer", "coated", "plastic"), row)}
        for t, row in d.items()
    }
    for m, d in _T4.items()
}
PAPER_TABLE_III = {
    "w/o CA": {"1-3": "1.14 +- 0.30", "4-6": "1.78 +- 0.80", "7-9": "N/A", "10-12": "N/A"},
    "w/ CA": {"1-3": "0.98 +- 0.15", "4-6": "0.83 +- 0.13", "7-9": "0.93 +- 0.12", "10-12": "0.84 +- 0.13"},
}
PAPER_TABLE_VI = {
    "RoTipBot": 0.949,
    "TAS (no CA)": 0.637,
    "S (no TA, no CA)": 0.282,
    "rigid tips": 0.0,
}  # TacRot-like: not in the paper


# Part of every stored result's key: bump it when a change alters what an episode does, so
# that a resumed bench never mixes results of the old code with the new.
RESULTS_VERSION = 7


@functools.lru_cache(maxsize=1)
def learned_models_digest() -> str:
    """What the shipped models compute, as a hash of their files: an episode run with other
    models is another result, never one to resume from."""
    h = hashlib.sha1()
    for p in (shipped_model(), shipped_model("ends"), shipped_detector()):
        h.update(p.read_bytes() if p is not None else b"-")
    return h.hexdigest()[:16]


def _key(kind: str, cfg: Any) -> str:
    doc = {
        "kind": kind,
        "cfg": cfg.to_dict() if hasattr(cfg, "to_dict") else list(cfg),
        "version": RESULTS_VERSION,
    }
    if getattr(cfg, "perception", "oracle") != "oracle":
        doc["models"] = learned_models_digest()
    blob = json.dumps(doc, sort_keys=True, default=str)
    return hashlib.sha1(blob.encode()).hexdigest()[:16]


def _run_one(job: tuple[str, Any]) -> dict[str, Any]:
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    kind, cfg = job
    t0 = time.perf_counter()
    res = run_sim_episode(cfg) if kind == "episode" else run_contact_trial(*cfg)
    res.setdefault("wall_s", time.perf_counter() - t0)  # episodes time themselves; trials are timed here
    res["environment"] = environment()
    res["job"] = _key(*job)  # which job this result answers: a foreign or renamed file is caught
    return res


def _result_path(out: Path, job: tuple[str, Any]) -> Path:
    """Where ``run_jobs`` keeps a job's result."""
    return out / "episodes" / f"{_key(*job)}.json"


def read_stored(path: Path, key: str) -> dict[str, Any] | None:
    """A stored result, or None when there is none; a corrupt, truncated or foreign file is
    moved aside to ``episodes/corrupt/`` with a warning naming it, so its job runs again."""
    if not path.is_file():
        return None
    try:
        res = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(res, dict) or res.get("job", key) != key:
            raise ValueError("not this job's result")
        return res
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        aside = path.parent / "corrupt" / path.name
        aside.parent.mkdir(exist_ok=True)
        os.replace(path, aside)
        warnings.warn(
            f"{path}: unreadable stored result ({exc}); moved to {aside}, its episode runs again",
            RuntimeWarning,
            stacklevel=2,
        )
        return None


def stored_jobs(jobs: list[tuple[str, Any]], out: Path) -> list[tuple[str, Any]]:
    """The jobs whose results ``run_jobs`` has already written to ``out/episodes`` (readable ones)."""
    return [j for j in jobs if read_stored(_result_path(out, j), _key(*j)) is not None]


def run_jobs(
    jobs: list[tuple[str, Any]],
    out: Path,
    workers: int = 1,
    progress: Progress = lambda x: x,
    backend: str = "local",
) -> list[dict[str, Any]]:
    """Every job's result, from ``out/episodes`` where it exists, else run: in this process,
    in ``workers`` local processes, or (``backend="ray"``) as Ray tasks on the cluster that
    ``RAY_ADDRESS`` names (a local one when unset). Each result is written as it arrives."""
    (out / "episodes").mkdir(parents=True, exist_ok=True)
    paths = [_result_path(out, j) for j in jobs]
    results: list[dict[str, Any] | None] = [read_stored(p, _key(*j)) for p, j in zip(paths, jobs)]
    todo = [i for i, r in enumerate(results) if r is None]

    def keep(i: int, res: dict[str, Any]) -> None:
        write_json(paths[i], res)
        results[i] = res

    if backend == "ray":
        for i, res in zip(todo, progress(_ray_map([jobs[i] for i in todo]))):
            keep(i, res)
    elif backend != "local":
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    elif workers > 1 and len(todo) > 1:
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            # written as each finishes, not in job order: an interrupt loses only the running ones
            futures = {pool.submit(_run_one, jobs[i]): i for i in todo}
            done = as_completed(futures)
            for _ in progress(range(len(futures))):
                fut = next(done)
                keep(futures[fut], fut.result())
    else:
        for i in progress(todo):
            keep(i, _run_one(jobs[i]))
    return [r for r in results if r is not None]


def _ray_map(jobs: list[tuple[str, Any]]) -> Iterable[dict[str, Any]]:
    """Results of ``_run_one`` over ``jobs`` as Ray tasks, in order."""
    try:
        import ray
    except ImportError as exc:
        raise RotipbotError("--backend ray needs the extra: pip install -e '.[cluster]'") from exc
    if not ray.is_initialized():
        ray.init(address=os.environ.get("RAY_ADDRESS"), ignore_reinit_error=True, log_to_driver=False)
    task = ray.remote(num_cpus=1)(_run_one)
    refs = [task.remote(j) for j in jobs]
    for ref in refs:
        yield ray.get(ref)


def _mean(xs: list[float]) -> float:
    return float(np.mean(xs)) if xs else float("nan")


def _abort_kind(aborted: dict[str, str]) -> str:
    """An abort's reason with its numbers left out, so that like aborts are counted together."""
    return re.sub(r"\d+(\.\d+)?", "#", aborted["reason"])


def _outcomes(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Why an SR is below 1: the share of exact grasps; the finished episodes that closed on
    more or fewer sheets than the target, and those whose count ran ahead of the sheets the
    simulator had fed (a sheet counted twice); the aborts by kind of reason."""
    done = [r for r in results if not r["aborted"]]
    return {
        "exact": _mean([float(r["grasped"] == r["target"]) for r in results]),
        "over": sum(r["grasped"] > r["target"] for r in done),
        "under": sum(r["grasped"] < r["target"] for r in done),
        "counted_ahead": sum(r["counted"] > r["grasped"] for r in done),
        "abort_kinds": dict(
            Counter(_abort_kind(r["aborted"]) for r in results if r["aborted"]).most_common()
        ),
    }


# ---- Table IV: against the state of the art ------------------------------------------------
GRASP_METHODS = ("RoTipBot", "RoTipBot (w/o counting)", "single sheet per closure")
# The stack holds more sheets than the target (the paper grasps ten pages from a stack), so a
# miscount grasps too many or too few instead of running out of sheets to feed.
SPARE_SHEETS = 5


def grasp_jobs(quick: bool, seed: int = 0, perception: str = DEFAULT_PERCEPTION) -> list[tuple[str, Any]]:
    """Each method x material x tilt; the single-sheet baseline (FlipBot / Flex&Flip are
    limited to one page per grasp closure) grasps one sheet per episode."""
    reps, n = (1, 3) if quick else (10, 10)
    tilts = (0.0, 60.0) if quick else (0.0, 30.0, 60.0)
    strategies = {
        "RoTipBot": (Strategy(), n),
        "RoTipBot (w/o counting)": (Strategy(counting=False), n),
        "single sheet per closure": (Strategy(), 1),
    }
    return [
        (
            "episode",
            EpisodeConfig(
                material=material,
                n_sheets=n + SPARE_SHEETS,
                target=target,
                stand_tilt_deg=tilt,
                strategy=strategy,
                perception=perception,
                seed=seed + r,
            ),
        )
        for r in range(reps)
        for strategy, target in strategies.values()
        for material in ("printer", "coated", "plastic")
        for tilt in tilts
    ]


def summarise_grasp(jobs: list[tuple[str, Any]], results: list[dict[str, Any]]) -> dict[str, Any]:
    rows: dict[str, Any] = {m: {} for m in GRASP_METHODS}
    every: dict[str, list[dict[str, Any]]] = {m: [] for m in GRASP_METHODS}
    for (_, cfg), res in zip(jobs, results):
        name = _method_of(cfg)
        rows[name].setdefault(cfg.material, {}).setdefault(str(int(cfg.stand_tilt_deg)), []).append(res)
        every[name].append(res)
    for name, by_mat in rows.items():
        for mat, by_tilt in by_mat.items():
            for tilt, rs in by_tilt.items():
                by_tilt[tilt] = {
                    "sr": _mean([r["success_rate"] for r in rs]),
                    "ppm": _mean([r["ppm"] for r in rs]),
                    "episodes": len(rs),
                    **_outcomes(rs),
                }
    totals = {
        name: {"sr": _mean([r["success_rate"] for r in rs]), "episodes": len(rs), **_outcomes(rs)}
        for name, rs in every.items()
        if rs
    }
    return {"methods": rows, "totals": totals, "paper": PAPER_TABLE_IV}


_GRASP_REFERENCE = {
    "RoTipBot": "RoTipBot",
    "RoTipBot (w/o counting)": "RoTipBot (w/o counting)",
    "single sheet per closure": "FlipBot (reported)",
}


def plot_grasp(result: dict[str, Any], path: Path) -> Path:
    """SR and PPM per material and tilt; the lines: the paper's numbers (FlipBot's as
    reported beside the single-sheet baseline)."""
    plt = pyplot()
    rows, paper = result["methods"], result["paper"]
    cells = sorted(
        {(mat, t) for by in rows.values() for mat, bt in by.items() for t in bt},
        key=lambda c: (("printer", "coated", "plastic").index(c[0]), int(c[1])),
    )
    groups = [f"{mat} {t} deg" for mat, t in cells]
    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for ax, key, label in zip(axes, ("sr", "ppm"), ("SR", "pages per minute")):
        grouped_bars(
            ax,
            groups,
            {m: [by.get(mat, {}).get(t, {}).get(key, np.nan) for mat, t in cells] for m, by in rows.items()},
            {
                m: [paper.get(_GRASP_REFERENCE[m], {}).get(t, {}).get(mat, {}).get(key) for mat, t in cells]
                for m in rows
            },
        )
        ax.set(ylabel=label)
    axes[0].set(ylim=(0, 1.1), title="Against the state of the art (Table IV)")
    return save_figure(fig, path, dpi=110)


def _method_of(cfg: EpisodeConfig) -> str:
    if cfg.target == 1:
        return "single sheet per closure"
    return "RoTipBot" if cfg.strategy.counting else "RoTipBot (w/o counting)"


# ---- Table VI: ablation ------------------------------------------------------------------
_NOISY = Strategy(vision_noise_deg=5.0, feed_timeout_s=20.0)  # Table II's orientation error
ABLATIONS = {
    "RoTipBot": ("rotip", _NOISY),
    "RoTipBot (+1 mm vision translation error)": (
        "rotip",
        replace(_NOISY, vision_noise_mm=1.0),
    ),  # Table II's full vision error
    "TAS (no CA)": ("rotip", replace(_NOISY, continuous_adjustment=False)),
    "S (no TA, no CA)": ("rotip", replace(_NOISY, continuous_adjustment=False, tactile_adjustment=False)),
    "rigid tips": (
        "rigid",
        replace(_NOISY, continuous_adjustment=False, tactile_adjustment=False),
    ),  # case 4: no skin, no TA, no CA
    "TacRot-like (+-720 deg)": ("tacrot", _NOISY),
}


def ablation_jobs(quick: bool, seed: int = 0, perception: str = DEFAULT_PERCEPTION) -> list[tuple[str, Any]]:
    """10 sheets (8 quick: still more than the +-720 deg tip can feed) per episode."""
    reps, n = (2, 8) if quick else (10, 10)
    return [
        (
            "episode",
            EpisodeConfig(
                n_sheets=n + SPARE_SHEETS, target=n, tip=tip, strategy=s, perception=perception, seed=seed + r
            ),
        )
        for r in range(reps)
        for tip, s in ABLATIONS.values()
    ]


def summarise_ablation(jobs: list[tuple[str, Any]], results: list[dict[str, Any]]) -> dict[str, Any]:
    rows: dict[str, Any] = {}
    for (_, cfg), res in zip(jobs, results):
        name = next(k for k, (tip, s) in ABLATIONS.items() if tip == cfg.tip and s == cfg.strategy)
        rows.setdefault(name, []).append(res)
    out = {}
    for name, rs in rows.items():
        out[name] = {
            "sr": _mean([r["success_rate"] for r in rs]),
            "episodes": len(rs),
            "aborts": [r["aborted"] for r in rs if r["aborted"]],
            "paper_sr": PAPER_TABLE_VI.get(name),
            **_outcomes(rs),
        }
    return {"variants": out}


def plot_ablation(result: dict[str, Any], path: Path) -> Path:
    vs = result["variants"]
    return bar_figure(
        path,
        list(vs),
        {"SR": [v["sr"] for v in vs.values()], "exact grasps": [v["exact"] for v in vs.values()]},
        {"SR": [v["paper_sr"] for v in vs.values()]},
        ylabel="share of episodes / SR",
        title="Ablation (Table VI)",
        width=8.0,
    )


# ---- Table III / Fig. 12: continuous adjustment -------------------------------------------
def feeding_jobs(quick: bool, seed: int = 0, perception: str = DEFAULT_PERCEPTION) -> list[tuple[str, Any]]:
    n, reps = (8, 1) if quick else (15, 3)
    return [
        (
            "episode",
            EpisodeConfig(
                n_sheets=n,
                target=n,
                strategy=Strategy(continuous_adjustment=ca),
                perception=perception,
                seed=seed + r,
            ),
        )
        for r in range(reps)
        for ca in (True, False)
    ]


def summarise_feeding(jobs: list[tuple[str, Any]], results: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for (_, cfg), res in zip(jobs, results):
        name = "w/ CA" if cfg.strategy.continuous_adjustment else "w/o CA"
        t = [0.0, *res["fed_at_s"]]  # ground truth: when each edge passed the active tip
        out.setdefault(name, {"per_sheet_s": [], "fed": [], "counted": [], "aborts": []})
        out[name]["per_sheet_s"].append(np.diff(t).tolist())
        out[name]["counted"].append(res["counted"])
        out[name]["fed"].append(res["grasped"])
        if res["aborted"]:
            out[name]["aborts"].append(res["aborted"])
    for v in out.values():
        v["by_pages"] = {}
        for lo in range(1, 16, 3):
            xs = [p[i] for p in v["per_sheet_s"] for i in range(lo - 1, lo + 2) if i < len(p)]
            if xs:
                v["by_pages"][f"{lo}-{lo + 2}"] = {
                    "mean_s": _mean(xs),
                    "std_s": float(np.std(xs)),
                    "n": len(xs),
                }
    return {"variants": out, "paper": PAPER_TABLE_III}


def plot_feeding(result: dict[str, Any], path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for k, (name, v) in enumerate(result["variants"].items()):
        per = v["per_sheet_s"]
        n = max((len(p) for p in per), default=0)
        data = [[p[i] for p in per if len(p) > i] for i in range(n)]
        if data:
            ax.boxplot(
                data,
                positions=np.arange(1, n + 1) + (k - 0.5) * 0.35,
                widths=0.3,
                patch_artist=True,
                boxprops={"facecolor": f"C{k}"},
                manage_ticks=False,
            )
            ax.plot([], [], color=f"C{k}", lw=6, label=name)
    ax.set(xlabel="sheet", ylabel="feed time (s)", title="Feed time per sheet (Table III / Fig. 12)")
    ax.legend()
    return save_figure(fig, path, dpi=110)


# ---- Table II: two-finger contact -------------------------------------------------------------


def contact_jobs(quick: bool, seed: int = 0, perception: str = DEFAULT_PERCEPTION) -> list[tuple[str, Any]]:
    trials = 4 if quick else 20
    return [("contact", (m, seed + t, 5.0, 5, perception)) for t in range(trials) for m in CONTACT_METHODS]


def summarise_contact(jobs: list[tuple[str, Any]], results: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for (_, (method, *_)), res in zip(jobs, results):
        out.setdefault(method, []).append(res)
    return {
        "methods": {
            m: {
                "one_finger_sr": _mean([r["one_finger"] for r in rs]),
                "two_finger_sr": _mean([r["two_finger"] for r in rs]),
                "trials": len(rs),
                "paper": PAPER_TABLE_II.get(m),
            }
            for m, rs in out.items()
        },
        "vision_noise_deg": 5.0,
    }


def plot_contact(result: dict[str, Any], path: Path) -> Path:
    ms = result["methods"]
    return bar_figure(
        path,
        list(ms),
        {
            "one finger": [r["one_finger_sr"] for r in ms.values()],
            "two fingers": [r["two_finger_sr"] for r in ms.values()],
        },
        {
            "one finger": [r["paper"] and r["paper"][0] for r in ms.values()],
            "two fingers": [r["paper"] and r["paper"][1] for r in ms.values()],
        },
        ylabel="contact SR",
        title=f"Contact reached, {result['vision_noise_deg']:g} deg vision noise (Table II)",
    )


# ---- learned perception in the loop ----------------------------------------------------------
def perception_jobs(quick: bool, seed: int = 0, perception: str | None = None) -> list[tuple[str, Any]]:
    """The same episodes with each perception: the oracle, the shipped models, and the
    learned contact with the oracle's edges (which tells a segmentation failure from a
    detection one); ``perception``: only the oracle and that one. Target 10 from 15 sheets,
    0 deg."""
    reps, (n, target) = (1, (8, 5)) if quick else (10, (15, 10))
    which = PERCEPTIONS if perception is None else tuple(dict.fromkeys(("oracle", perception)))
    return [
        ("episode", EpisodeConfig(material=m, n_sheets=n, target=target, perception=p, seed=seed + r))
        for r in range(reps)
        for p in which
        for m in ("printer", "coated", "plastic")
    ]


def summarise_perception(jobs: list[tuple[str, Any]], results: list[dict[str, Any]]) -> dict[str, Any]:
    rows: dict[str, Any] = {}
    for (_, cfg), res in zip(jobs, results):
        c = rows.setdefault(cfg.perception, {}).setdefault(
            cfg.material,
            {
                "sr": [],
                "exact": [],
                "ppm": [],
                "aborts": [],
                "fed": [],
                "counted": [],
                "grasped": [],
                "wall_s": [],
                "robot_s": [],
            },
        )
        for k, v in (
            ("fed", len(res["fed_at_s"])),
            ("counted", res["counted"]),
            ("grasped", res["grasped"]),
            ("wall_s", res["wall_s"]),
            ("robot_s", res["robot_time_s"]),
        ):
            c[k].append(v)
        if res.get("press"):  # pressed at all: the wrist's estimate against the tips' true normal force
            c.setdefault("press_error_N", []).append(res["press"]["error_N"])
        c["sr"].append(res["success_rate"])
        c["exact"].append(float(res["grasped"] == cfg.target))
        c["ppm"].append(res["ppm"])
        if res["aborted"]:
            c["aborts"].append(res["aborted"])
    for by in rows.values():
        for mat, c in by.items():
            by[mat] = {
                "sr": _mean(c["sr"]),
                "exact": _mean(c["exact"]),
                "ppm": _mean(c["ppm"]),
                "episodes": len(c["sr"]),
                "aborts": c["aborts"],
                "fed": c["fed"],
                "counted": c["counted"],
                "grasped": c["grasped"],
                "wall_per_robot_s": sum(c["wall_s"]) / max(sum(c["robot_s"]), 1e-9),
                "press_error_N": c.get("press_error_N", []),
            }
    return {"perception": rows, "target": jobs[0][1].target if jobs else None}


def plot_perception(result: dict[str, Any], path: Path) -> Path:
    rows = result["perception"]
    mats = [m for m in ("printer", "coated", "plastic") if any(m in by for by in rows.values())]
    return bar_figure(
        path,
        mats,
        {p: [by.get(m, {}).get("sr", np.nan) for m in mats] for p, by in rows.items()},
        ylabel="SR",
        title=f"Perception in the loop, target {result['target']}",
    )


# ---- Sec. V-D-3: fabrics and the failure cases ------------------------------------------------
FABRICS = (
    "silk",
    "cotton",
    "felt",
    "denim",
    "cotton-high-friction",
    "printer-wrinkled",
)  # the last two: the paper's failure cases


def fabrics_jobs(quick: bool, seed: int = 0, perception: str = DEFAULT_PERCEPTION) -> list[tuple[str, Any]]:
    """Single-layer (1 of 3) and multi-layer (3 of 5) grasps of each fabric and failure case."""
    reps = 1 if quick else 5
    strategy = Strategy(
        feed_timeout_s=12.0 if quick else 40.0
    )  # a layer that does not move within it will not
    return [
        (
            "episode",
            EpisodeConfig(
                material=m, n_sheets=n, target=t, strategy=strategy, perception=perception, seed=seed + r
            ),
        )
        for r in range(reps)
        for m in FABRICS
        for n, t in ((3, 1), (5, 3))
    ]


def summarise_fabrics(jobs: list[tuple[str, Any]], results: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for (_, cfg), res in zip(jobs, results):
        key = "single" if cfg.target == 1 else "multi"
        c = out.setdefault(cfg.material, {}).setdefault(key, {"sr": [], "aborts": []})
        c["sr"].append(res["success_rate"])
        if res["aborted"]:
            c["aborts"].append(res["aborted"])
    for by in out.values():
        for k, c in by.items():
            by[k] = {"sr": _mean(c["sr"]), "episodes": len(c["sr"]), "aborts": c["aborts"]}
    return {
        "materials": out,
        "paper": "fabrics: single layer near 100 %; multi-layer hard with varying thickness and high "
        "inter-layer friction; high-friction layers and wrinkled paper fail",
    }


def plot_fabrics(result: dict[str, Any], path: Path) -> Path:
    ms = result["materials"]
    return bar_figure(
        path,
        list(ms),
        {k: [by.get(k, {}).get("sr", np.nan) for by in ms.values()] for k in ("single", "multi")},
        ylabel="SR",
        title="Fabrics and the failure cases (Sec. V-D-3)",
        width=8.0,
    )


_OUTCOME_HEAD = (
    "exact grasps | closed on more | closed on fewer | count ran ahead of the sheets fed | aborted |"
)


def _outcome_cells(r: dict[str, Any]) -> str:
    """The ``_outcomes`` of a row as the table cells under ``_OUTCOME_HEAD``."""
    aborts = "; ".join(f"{n} x {k}" for k, n in r["abort_kinds"].items()) or "-"
    return f"{r['exact']:.2f} | {r['over']} | {r['under']} | {r['counted_ahead']} | {aborts}"


def markdown_report(sections: dict[str, dict[str, Any]]) -> str:
    lines = ["# RoTipBot in simulation: our numbers beside the paper's", ""]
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
                    p = paper.get(_GRASP_REFERENCE[m], {}).get(tilt, {}).get(mat)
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
                    "; ".join(f"{n} x {k}" for k, n in Counter(_abort_kind(a) for a in c["aborts"]).items())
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
                f"| learned perception (segment + detect + count) | {cost['perception_ms']:.1f} (budget {cost['budget_ms']:.1f} at 30 Hz) |",
                f"| with the simulated sensor's rendering | {cost['with_render_ms']:.1f} |",
                "",
            ]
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
            "| bench | perception | commit | rotipbot | MuJoCo | onnxruntime | machine | time |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for n, r in made.items():
            e, v = r["environment"], r["environment"]["versions"]
            lines.append(
                f"| {n} | {r.get('perception_mode', '-')} | {e['commit']} | {v['rotipbot']} | "
                f"{v['mujoco']} | {v['onnxruntime']} | {e['machine']} | {e['time']} |"
            )
        lines.append("")
    return "\n".join(lines) + "\n"
