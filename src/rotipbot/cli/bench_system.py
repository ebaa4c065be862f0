"""`rotipbot bench` for whole episodes: Tables II, III, IV, VI, the fabrics and the perception in the loop."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any

import typer

from rotipbot.cli.common import (
    DEFAULT_WORKERS,
    Backend,
    EdgesOpt,
    OutDir,
    PerceptionOpt,
    Quick,
    SegmenterOpt,
    Stored,
    TimestepOpt,
    Workers,
    _check_perception,
    _progress,
    _run,
    bench,
    console,
)
from rotipbot.exceptions import InvalidInputError


def _system_bench(
    name: str,
    out: Path,
    quick: bool,
    workers: int,
    seed: int,
    backend: str = "local",
    stored: bool = False,
    missing_ok: bool = False,
    perception: str | None = None,
    edges: Path | None = None,
    reps: int | None = None,
    edge_conf: float | None = None,
    materials: str | None = None,
    segmenter: Path | None = None,
    timestep: float | None = None,
) -> dict | None:
    """Run one system bench's episodes (resuming from DIR/episodes) and write DIR/<name>.json;
    ``stored``: run nothing, summarise the episodes already in DIR/episodes (none there: an
    error, or with ``missing_ok`` None)."""
    from rotipbot._atomic import write_atomic, write_json
    from rotipbot.experiments.system import BENCHES
    from rotipbot.experiments.system.report import markdown_report
    from rotipbot.experiments.system.runner import only_materials, run_jobs, stored_results

    if name != "perception" or perception is not None:  # the perception bench runs all three by default
        perception = _check_perception(perception)
    bench_ = BENCHES[name]
    jobs = bench_.jobs(quick, seed, perception, reps)
    if materials is not None:
        jobs = only_materials(jobs, tuple(m.strip() for m in materials.split(",")), name)
    models = {
        "segmenter": None if segmenter is None else str(segmenter),
        "edges": None if edges is None else str(edges),
        "edge_conf": edge_conf,
    }
    jobs = [(k, c.with_models(**models)) if k == "episode" else (k, c) for k, c in jobs]
    if timestep is not None:
        jobs = [
            (k, replace(c, timestep=timestep) if k == "episode" else c._replace(timestep=timestep))
            for k, c in jobs
        ]
    n_jobs = len(jobs)
    if stored:
        jobs, results = stored_results(jobs, out)
        if not jobs:
            if missing_ok:
                console.print(f"{name}: no stored episodes in {out / 'episodes'}, left out of the report")
                return None
            raise InvalidInputError(f"no stored episodes of bench {name} in {out / 'episodes'}")
    else:
        results = run_jobs(
            jobs, out, workers, progress=_progress(f"{name}: {len(jobs)} episodes"), backend=backend
        )
    summary = bench_.summarise(jobs, results)
    if name == "perception" and not stored:
        from rotipbot.experiments.perception_cost import perception_cost

        summary["cost"] = perception_cost(
            edges=None if edges is None else str(edges),
            segmenter=None if segmenter is None else str(segmenter),
        )
    from rotipbot.experiments.provenance import environment, episodes_run

    summary.update(
        environment=environment(),
        episodes_run=episodes_run(results),
        quick=quick,
        reps=reps,
        seed=seed,
        perception_mode=(
            "all three" if perception is None else " and ".join(dict.fromkeys(("oracle", perception)))
        )
        if name == "perception"
        else perception,
        wall_s=sum(r.get("wall_s", 0.0) for r in results),
        edges=None if edges is None else str(edges),
        segmenter=None if segmenter is None else str(segmenter),
        edge_conf=edge_conf,
        timestep=sorted({c.timestep for _, c in jobs}),
        only_materials=materials,  # not "materials": the fabrics summary's own key
        episodes_stored=len(jobs),
        episodes_total=n_jobs,
    )
    write_json(out / f"{name}.json", summary)
    bench_.plot(summary, out / f"{name}.png")
    report = markdown_report({name: summary})
    write_atomic(out / f"{name}.md", lambda p: p.write_text(report))
    console.print(report)
    console.print(f"wrote {out / (name + '.json')}, {out / (name + '.md')} and {out / (name + '.png')}")
    return summary


RepsOpt = Annotated[
    int | None,
    typer.Option(
        "--reps",
        min=1,
        help="Episodes per cell of the table (seeds SEED, SEED+1, ...) instead of the bench's own number; "
        "the episodes stored by a smaller run are reused.",
    ),
]
MaterialsOpt = Annotated[
    str | None,
    typer.Option(
        help="Comma-separated materials: only their episodes run and are reported (default: every "
        "material of the bench's table).",
    ),
]
EdgeConfOpt = Annotated[
    float | None,
    typer.Option(
        help="The score the YOLO detector's sheet ends must reach in the learned episodes (default: the "
        "detector's own, 0.25); choose it on recorded feedings with `bench count-replay --conf`.",
    ),
]


def _system_bench_command(name: str, doc: str) -> None:
    """One ``bench <name>`` command per system bench; the name is bound here, not exposed as an option."""

    def _cmd(
        out: OutDir = Path(f"results/{name}"),
        quick: Quick = False,
        workers: Workers = DEFAULT_WORKERS,
        backend: Backend = "local",
        seed: int = 0,
        stored: Stored = False,
        perception: PerceptionOpt = None,
        edges: EdgesOpt = None,
        edge_conf: EdgeConfOpt = None,
        reps: RepsOpt = None,
        materials: MaterialsOpt = None,
        segmenter: SegmenterOpt = None,
        timestep: TimestepOpt = None,
    ) -> None:
        _run(
            _system_bench,
            name,
            out,
            quick,
            workers,
            seed,
            backend,
            stored,
            perception=perception,
            edges=edges,
            reps=reps,
            edge_conf=edge_conf,
            materials=materials,
            segmenter=segmenter,
            timestep=timestep,
        )

    _cmd.__doc__ = doc
    bench.command(name)(_cmd)


for _name, _doc in (
    ("contact", "Two-finger contact by method, 5 deg vision noise (paper Table II)."),
    ("feeding", "Feed time per sheet with and without continuous adjustment (Table III, Fig. 12)."),
    ("grasp", "SR and PPM per material and stand tilt, RoTipBot vs baselines (Table IV)."),
    ("ablation", "RoTipBot, TAS, S, rigid tips, TacRot-like tip (Table VI)."),
    (
        "fabrics",
        "Single- and multi-layer fabric grasps and the two failure cases: high-friction layers, wrinkled paper (Sec. V-D-3).",
    ),
    (
        "perception",
        "The same episodes with the simulator's ground-truth perception and with the shipped models in the loop.",
    ),
):
    _system_bench_command(_name, _doc)


def _squeeze_section(out: Path, seed: int, stored: bool, quick: bool) -> dict[str, Any] | None:
    """The squeeze study beside the episode benches: the report judges its force ordering
    too, on the 3-D sheet in a full run (8 min) and on the strip in a quick one (half a
    minute). ``stored``: what an earlier run left under OUT, if anything, its figure drawn
    again from it (as the episode benches' are)."""
    import json

    from rotipbot.experiments.squeeze import SqueezeConfig, plot_squeeze, run_squeeze, write_squeeze

    path = out / "squeeze.json"
    if stored:
        if not path.exists():
            return None
        stored_result: dict[str, Any] = json.loads(path.read_text())
        plot_squeeze(stored_result, out / "squeeze.png")
        return stored_result
    cfg = SqueezeConfig(seed=seed, sheet="strip" if quick else "3d")
    result = _run(run_squeeze, cfg, progress=_progress("squeezing"))
    write_squeeze(result, out)
    return result


@bench.command("all")
def bench_all(
    out: OutDir = Path("results/all"),
    quick: Quick = False,
    workers: Workers = DEFAULT_WORKERS,
    backend: Backend = "local",
    seed: int = 0,
    stored: Stored = False,
    perception: PerceptionOpt = None,
    edges: EdgesOpt = None,
    edge_conf: EdgeConfOpt = None,
    reps: RepsOpt = None,
    timestep: TimestepOpt = None,
    docs: Annotated[
        Path | None,
        typer.Option(
            "--docs",
            help="Also write the report to this Markdown file, its figures copied into the folder "
            "of the same name (docs/results.md: docs/results/*.png), the generated results page of the docs.",
            dir_okay=False,
        ),
    ] = None,
) -> None:
    """Every system bench, then one Markdown report beside the paper's numbers (``--stored``:
    the report of what the benches under OUT have stored so far, running nothing)."""
    import time

    from rotipbot._atomic import write_atomic
    from rotipbot.experiments.system.report import markdown_report

    t0 = time.perf_counter()
    perception = _check_perception(perception)
    runs = {
        n: _run(
            _system_bench,
            n,
            out / n,
            quick,
            workers,
            seed,
            backend,
            stored,
            missing_ok=True,
            perception=perception,
            edges=edges,
            reps=reps,
            edge_conf=edge_conf,
            timestep=timestep,
        )
        for n in ("contact", "feeding", "grasp", "ablation", "fabrics")
    }
    sections = {n: r for n, r in runs.items() if r is not None}
    squeeze = _squeeze_section(out / "squeeze", seed, stored, quick)
    if squeeze is not None:
        sections["squeeze"] = squeeze
    done = (
        "Summarised from the stored episodes, nothing run"
        if stored
        else f"Total wall time: {time.perf_counter() - t0:.0f} s"
    )
    text = (
        markdown_report(sections, every_trend=True)
        + f"\n{done} ({'--quick' if quick else 'full'}, {workers} worker(s)).\n"
    )

    def report(figure: Callable[[str], str]) -> str:
        return text + "\n## Figures\n\n" + "".join(f"![{n}]({figure(n)})\n" for n in sections)

    write_atomic(out / "report.md", lambda p: p.write_text(report(lambda n: f"{n}/{n}.png")))
    console.print(f"wrote {out / 'report.md'}")
    if docs is not None:
        figures = docs.with_suffix("")
        figures.mkdir(parents=True, exist_ok=True)
        for n in sections:
            png = out / n / f"{n}.png"
            write_atomic(figures / f"{n}.png", lambda p, png=png: p.write_bytes(png.read_bytes()))
        write_atomic(docs, lambda p: p.write_text(report(lambda n: f"{figures.name}/{n}.png")))
        console.print(f"wrote {docs} and its figures")
