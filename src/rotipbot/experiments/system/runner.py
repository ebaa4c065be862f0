"""Running a bench's episodes: each job seeded and stored as one JSON file under ``DIR/episodes``,
so a bench run again skips what is already there (an interrupted bench resumes); ``workers > 1``
spreads episodes over local processes (or a Ray cluster) with identical results. Every job list
runs repetition by repetition (all cells of seed 0, then of seed 1, ...), so a bench stopped
early leaves every cell of its table with about the same number of episodes."""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from rotipbot._atomic import write_json
from rotipbot.exceptions import InvalidInputError, RotipbotError
from rotipbot.experiments.provenance import environment
from rotipbot.materials import get_material
from rotipbot.perception.edges import shipped_detector
from rotipbot.perception.learned import shipped_model
from rotipbot.sim.episode import (
    ContactTrial,
    run_contact_trial,
    run_sim_episode,
)

Progress = Callable[[Iterable[Any]], Iterable[Any]]
# One BLAS thread per worker process: an episode's matrices are small, and each idle OpenBLAS
# thread spins on a core the other workers need (measured: a worker's main thread at 50-70 %
# of a core beside its spinning BLAS thread, with two workers on two cores).
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def repetitions(reps: int | None, default: int) -> int:
    """Episodes per cell of a bench's table: ``reps``, or the bench's own number. Seeds
    ``seed .. seed + reps - 1`` and jobs in repetition order, so a bench run with more
    repetitions later reuses every stored episode of the smaller run."""
    if reps is None:
        return default
    if isinstance(reps, bool) or not isinstance(reps, int) or reps < 1:
        raise InvalidInputError(f"repetitions per cell must be a whole number >= 1, got {reps!r}")
    return reps


def only_materials(
    jobs: list[tuple[str, Any]], materials: tuple[str, ...], bench: str
) -> list[tuple[str, Any]]:
    """The episodes of ``jobs`` on ``materials``, so that a question about one material does
    not pay for the others; a name no material has, or none of the bench's, is refused."""
    for m in materials:
        get_material(m)
    chosen = [(k, c) for k, c in jobs if getattr(c, "material", None) in materials]
    if not chosen:
        have = sorted({c.material for _, c in jobs if hasattr(c, "material")})
        raise InvalidInputError(
            f"bench {bench} has no episodes of {', '.join(materials)}"
            + (f" (its materials: {', '.join(have)})" if have else " (its trials are not per material)")
        )
    return chosen


# Part of every stored result's key: bump it when a change alters what an episode does, so
# that a resumed bench never mixes results of the old code with the new.
RESULTS_VERSION = 10  # 10: the simulated membrane is indented along each sheet's normal, no height-field mesa beside a buckle
# The same for episodes on learned perception only: bump it when the code between the models
# and the strategy (the segmenter's post-processing, the counter for detectors that lose
# edges) or the simulated sensor's images change what they do; oracle episodes keep their keys.
PERCEPTION_VERSION = 13  # 13: a track's edge may seem to move back 1.5 mm (1 mm before)
# The learned perception that stored episodes may have run with before the current one,
# newest first: (the shipped models' digest, PERCEPTION_VERSION) of each earlier release. A
# summary of stored episodes (--stored) finds theirs and names what they ran with; a bench
# never resumes from them. Add the pair in force whenever either of the two changes.
EARLIER_PERCEPTION: tuple[tuple[str, int], ...] = (("5a1c3ecc882fd93b", 12),)
# And for episodes without the tactile adjustment ("S", rigid tips): 2 since their press reads
# the wrist's total alone, halved, as a robot without the tactile split must.
UNTACTILE_PRESS_VERSION = 2


def file_digest(path: Path) -> str:
    """A model file's identity in stored results: the first 16 hex digits of its SHA-1, read
    each time (not cached: a model retrained in place is another model)."""
    return hashlib.sha1(path.read_bytes()).hexdigest()[:16]


def learned_models_digest() -> str:
    """What the shipped models compute, as a hash of their files: an episode run with other
    models is another result, never one to resume from."""
    h = hashlib.sha1()
    for p in (shipped_model(), shipped_detector()):
        h.update(p.read_bytes() if p is not None else b"-")
    return h.hexdigest()[:16]


def _learned(cfg: Any) -> bool:
    return getattr(cfg, "perception", "oracle") != "oracle"


def _keys(
    kind: str, cfg: Any, versions: Sequence[int], perception: tuple[str, int] | None = None
) -> list[str]:
    """The job's key under each results version: what the job is (its config, models and
    code versions) is read once, its model files hashed once. ``perception``: the learned
    perception's (models digest, PERCEPTION_VERSION) if not the current one's."""
    doc: dict[str, Any] = {
        "kind": kind,
        "cfg": cfg.to_dict() if kind == "episode" else ContactTrial(*cfg).key_fields(),
    }
    if _learned(cfg):
        doc["models"], doc["perception_version"] = perception or (learned_models_digest(), PERCEPTION_VERSION)
    strategy = getattr(cfg, "strategy", None)
    if strategy is not None and not strategy.tactile_adjustment:
        doc["press_version"] = UNTACTILE_PRESS_VERSION
    for name in ("edges", "segmenter"):  # another sheet-end finder or segmenter: its file is part of the job
        if getattr(cfg, name, None):
            doc[f"{name}_model"] = file_digest(Path(getattr(cfg, name)))
    return [
        hashlib.sha1(json.dumps({**doc, "version": v}, sort_keys=True, default=str).encode()).hexdigest()[:16]
        for v in versions
    ]


def _key(kind: str, cfg: Any) -> str:
    return _keys(kind, cfg, (RESULTS_VERSION,))[0]


def _run_one(job: tuple[str, Any]) -> dict[str, Any]:
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    kind, cfg = job
    t0 = time.perf_counter()
    res = run_sim_episode(cfg) if kind == "episode" else run_contact_trial(*cfg)
    res.setdefault("wall_s", time.perf_counter() - t0)  # episodes time themselves; trials are timed here
    res["environment"] = environment()
    res["job"] = _key(*job)  # which job this result answers: a foreign or renamed file is caught
    return res


def exit_with_parent(parent: int, every_s: float = 1.0) -> None:
    """Watch, from a bench's worker, that the bench process ``parent`` still runs, and end
    the worker once it is gone: a bench killed from outside (SIGTERM, an OOM kill) must not
    leave workers running episodes whose results nobody will collect, on the cores the next
    run needs."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(every_s)
        os._exit(1)

    threading.Thread(target=watch, name="rotipbot-exit-with-parent", daemon=True).start()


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
        if _restarted(res):
            raise ValueError("its simulated world restarted at t = 0 mid-episode (an unstable step)")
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


def _restarted(res: dict[str, Any]) -> bool:
    """An episode whose clock ran backwards: MuJoCo reset its world after an unstable step
    (before the cell ended such an episode by name), so what it scored is not an episode."""
    t = [e["t"] for e in res.get("events", [])]
    return any(b < a for a, b in zip(t, t[1:])) or any(f < 0 for f in res.get("fed_at_s", []))


def stored_results(
    jobs: list[tuple[str, Any]], out: Path
) -> tuple[list[tuple[str, Any]], list[dict[str, Any]]]:
    """The jobs with a result in ``out/episodes`` and those results: each from this code, or
    else from the newest earlier ``RESULTS_VERSION`` stored, marked with the version it ran
    under (``results_version``); a learned one perhaps from earlier shipped models or
    perception code (``EARLIER_PERCEPTION``), marked with them (``perception_code``). A
    summary of an older run (``--stored``) so says what it summarises; ``run_jobs`` never
    resumes from such a result, it runs the job again."""
    found: list[tuple[tuple[str, Any], dict[str, Any]]] = []
    versions = range(RESULTS_VERSION, 0, -1)
    for j in jobs:
        who: list[tuple[str, int] | None] = [None, *EARLIER_PERCEPTION] if _learned(j[1]) else [None]
        keys = {p: _keys(*j, versions, p) for p in who}
        # the newest simulation first, then the newest perception
        for (i, version), p in itertools.product(enumerate(versions), who):
            res = read_stored(out / "episodes" / f"{keys[p][i]}.json", keys[p][i])
            if res is not None:
                earlier = (
                    {} if p is None else {"perception_code": {"models": p[0], "perception_version": p[1]}}
                )
                found.append((j, {**res, "results_version": version, **earlier}))
                break
    return [j for j, _ in found], [r for _, r in found]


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
        for var in BLAS_THREAD_VARS:  # read by each worker as it loads numpy
            os.environ.setdefault(var, "1")
        with ProcessPoolExecutor(
            workers, mp_context=get_context("spawn"), initializer=exit_with_parent, initargs=(os.getpid(),)
        ) as pool:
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
