"""`rotipbot bench` for the tactile perception: contact plane, segmentation, edges, sheet ends, counting."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from rotipbot.cli.common import (
    BASELINE_EDGES,
    BASELINE_RGB,
    COLOUR_MIXED,
    CalibrationOpt,
    EdgesOpt,
    OutDir,
    TimestepOpt,
    _fail,
    _progress,
    _run,
    _table,
    bench,
    console,
    on_host,
)
from rotipbot.exceptions import RotipbotError
from rotipbot.perception.edges import DETECTOR_CONF, check_score
from rotipbot.sensor.calibration import (
    DEFAULT_SENSOR,
    load_calibration,
)


@bench.command("plane")
def bench_plane(
    out: OutDir = Path("results/plane"),
    calibration: CalibrationOpt = DEFAULT_SENSOR,
    seed: Annotated[int, typer.Option(help="Seed of masks, imperfections and RANSAC.")] = 0,
    source: Annotated[
        str, typer.Option(help="geometry: degraded contact masks; images: rendered tactile images, segmented")
    ] = "geometry",
    segmenter: Annotated[
        str, typer.Option(help="for images: learned (the shipped model) or classical")
    ] = "learned",
    by_modality: Annotated[
        bool,
        typer.Option(
            "--by-modality",
            help="Also compare tactile, vision (ArUco + depth) and wrist force in the simulated cell.",
        ),
    ] = False,
) -> None:
    """Plane-estimation sweep, -45..45 deg (paper Sec. V-B-1, Fig. 9)."""
    from rotipbot.experiments.plane import (
        PlaneSweepConfig,
        run_plane_sweep,
        write_plane_results,
    )
    from rotipbot.tactile.optics import load_optics

    if source not in ("geometry", "images"):
        _fail(ValueError(f"--source must be geometry or images, got {source!r}"))
    if segmenter not in ("learned", "classical"):
        _fail(ValueError(f"--segmenter must be learned or classical, got {segmenter!r}"))
    model = _run(load_calibration, calibration)
    optics = _run(load_optics, calibration) if source == "images" else None
    seg, seg_name = None, "classical (background difference)"
    if source == "images" and segmenter == "learned":
        from rotipbot.perception.learned import OnnxSegmenter, shipped_model

        path = shipped_model()
        if path is None:
            _fail(
                RotipbotError(
                    "no shipped segmentation model: train one (`rotipbot train segmentation`) or use --segmenter classical"
                )
            )
        seg = _run(OnnxSegmenter, path)
        seg_name = f"{seg.name} (shipped)"
    result = _run(
        run_plane_sweep,
        model,
        PlaneSweepConfig(seed=seed),
        progress=_progress("plane sweep"),
        optics=optics,
        segmenter=seg,
        segmenter_name=seg_name,
    )
    if by_modality:
        from rotipbot.experiments.plane import run_by_modality

        result["by_modality"] = _run(
            run_by_modality, seed=seed, progress=_progress("tactile vs vision vs force (simulated cell)")
        )
    json_path, png_path = write_plane_results(result, out)
    table = _table(
        f"Tactile contact-plane estimation from {source} (91 poses, -45..45 deg)"
        + (f", {result['segmenter']}" if source == "images" else ""),
        "",
        "ours",
        "paper",
    )
    table.add_row("mean error (deg)", f"{result['mean_error_deg']:.3f}", "1.51")
    table.add_row("max error (deg)", f"{result['max_error_deg']:.3f}", "-")
    table.add_row(
        "frames / s" if source == "images" else "masks / s", f"{result['frames_per_second']:.0f}", "-"
    )
    if source == "images":
        table.add_row("rendered frames / s", f"{result['render_frames_per_second']:.0f}", "-")
    console.print(table)
    if by_modality:
        mt = _table(
            "Plane normal by modality, simulated cell (mean / max error, deg)",
            "modality",
            "ours",
            "paper mean",
        )
        for m, r in result["by_modality"]["modalities"].items():
            ours = (
                "-"
                if r["mean_error_deg"] is None
                else f"{r['mean_error_deg']:.2f} / {r['max_error_deg']:.2f} ({r['trials']} trials)"
            )
            mt.add_row(m, ours, f"{r['paper_mean_deg']}")
        console.print(mt)
    console.print(f"wrote {json_path} and {png_path}")


@bench.command("segmentation")
def bench_segmentation(
    out: OutDir = Path("results/segmentation"),
    data_dir: Annotated[
        Path, typer.Option("--data", help="Dataset from `rotipbot data segmentation`.")
    ] = Path("results/data/segmentation"),
    model: Annotated[
        list[Path] | None,
        typer.Option(
            help="ONNX model(s) to compare; default: the shipped one and, in a checkout, the colour-mixed and RGB-only models."
        ),
    ] = None,
    limit: int | None = None,
    real: Annotated[
        bool,
        typer.Option(
            "--real",
            help="Real frames of two GelSight sensors (taxim's calibration packs) instead of rendered ones.",
        ),
    ] = False,
    cache: Annotated[Path, typer.Option(help="Where --real keeps the taxim wheel and its packs.")] = Path(
        "results/cache/taxim"
    ),
    download: Annotated[
        bool, typer.Option(help="Let --real fetch the taxim wheel with pip when the cache lacks it.")
    ] = True,
    adapt: Annotated[
        int,
        typer.Option(
            help="--real: fine-tune the shipped model on at most this many frames per sensor (0: no adaptation row; needs the train extra)."
        ),
    ] = 10,
    adapt_epochs: int = 15,
    seed: int = 0,
) -> None:
    """Contact segmentation: held-out mIoU and frames/s of each segmenter (Appendix A, Table VII), or with --real on real frames."""
    from rotipbot.perception.learned import OnnxSegmenter, shipped_model

    models = model or [
        m for m in [shipped_model(), COLOUR_MIXED, BASELINE_RGB] if m is not None and m.is_file()
    ]
    segs = [_run(OnnxSegmenter, m) for m in models]
    labels = _model_labels([s.name for s in segs], models, shipped_model())
    if real:
        from rotipbot.experiments.provenance import write_result
        from rotipbot.experiments.real_frames import (
            fetch_taxim,
            plot_real,
            run_real_bench,
        )
        from rotipbot.perception.segmentation import ClassicalSegmenter, OtsuBlobSegmenter

        packs = _run(fetch_taxim, cache, download)
        named = {
            **dict(zip(labels, segs)),
            "classical (background difference)": ClassicalSegmenter(),
            "Otsu (blurred difference, Otsu threshold, largest blob)": OtsuBlobSegmenter(),
        }
        inits = {
            label: m
            for label, m in (("shipped", shipped_model()), ("colour-mixed", COLOUR_MIXED))
            if adapt > 0 and m is not None and m.is_file()
        }
        result = _run(
            run_real_bench, packs, named, inits, adapt, adapt_epochs, seed, progress=_progress("sensors")
        )
        json_path, png_path = (
            write_result(out / "segmentation_real.json", result),
            plot_real(result, out / "segmentation_real.png"),
        )
        table = _table(
            f"Contact segmentation on real frames ({result['metric']})", "segmenter", *result["sensors"]
        )
        for row in dict.fromkeys(r for v in result["sensors"].values() for r in v["rows"]):
            cells = [v["rows"].get(row, {}) for v in result["sensors"].values()]
            table.add_row(
                row,
                *[
                    (
                        "skipped"
                        if "skipped" in c
                        else f"{c['mean_iou']:.3f} (min {c['min_iou']:.2f}, {c['frames']} frames)"
                    )
                    if c
                    else "-"
                    for c in cells
                ],
            )
        console.print(table)
        for name, v in result["sensors"].items():
            c = v["label_consistency"]
            console.print(
                f"{name}: the labels' own consistency (each test frame's labelled centre, the adaptation "
                f"frames' median radius {c['radius_px']:.0f} px; labelled radii "
                f"{c['labelled_radii_px'][0]:.0f}-{c['labelled_radii_px'][1]:.0f} px): "
                f"{c['mean_iou']:.3f} (min {c['min_iou']:.2f})"
            )
        for v in result["sensors"].values():
            for row, c in v["rows"].items():
                if "skipped" in c:
                    console.print(f"[yellow]{row}: {c['skipped']}[/]")
        console.print(f"wrote {json_path} and {png_path}")
        return
    from rotipbot.experiments.segmentation import (
        run_segmentation_bench,
        write_segmentation,
    )

    result = _run(run_segmentation_bench, data_dir, list(zip(labels, segs)), limit)
    json_path, png_path = write_segmentation(result, out)
    table = _table(
        f"Contact segmentation, {result['val_images']} held-out images", "segmenter", "mIoU (%)", "frames/s"
    )
    for r in result["rows"]:
        table.add_row(r["segmenter"], f"{100 * r['miou']:.2f}", f"{r['frames_per_second']:.0f}")
    console.print(table)
    console.print(on_host(result["host"]))
    console.print(f"paper: {result['paper']}; wrote {json_path} and {png_path}")


def _model_labels(names: list[str], paths: list[Path], shipped: Path | None) -> list[str]:
    """A row label per model: its card's name, "(shipped)" for the package's, and its file
    where two models share a name (a retrained copy), so that no row replaces another."""
    labels = [
        n + (" (shipped)" if shipped is not None and p == shipped else "") for n, p in zip(names, paths)
    ]
    return [f"{lab} ({p})" if labels.count(lab) > 1 else lab for lab, p in zip(labels, paths)]


def _edge_finder(edges: Path | None = None, segmenter: Path | None = None):
    """The perception in the loop (:class:`LearnedPerception`: the shipped or given contact
    segmenter and sheet-end finder) as ``(frame, its no-contact frame) -> sheet-end centres``,
    and its description."""
    from rotipbot.hardware.interfaces import TactileFrame
    from rotipbot.perception.pipeline import LearnedPerception

    perception = _run(LearnedPerception, segmenter, edges)
    pose = np.eye(4)

    def find(img, ref):
        frame = TactileFrame(img, 0.0, 0.0, pose, ref)
        return perception.edges(frame, perception.contact(frame))

    return find, perception.finder


def _detector(path: Path | None, model, optics):
    """The detector behind the shipped segmenter, which compares with the rendered sensor's no-contact frame."""
    from rotipbot.perception.edges import load_detector
    from rotipbot.tactile import TactileRenderer

    return _run(load_detector, path, TactileRenderer(model, optics).reference(np.random.default_rng(0)))


@bench.command("edges")
def bench_edges(
    out: OutDir = Path("results/edges"),
    calibration: CalibrationOpt = DEFAULT_SENSOR,
    model: Annotated[Path | None, typer.Option(help="ONNX detector; default: the shipped one.")] = None,
    sequences: Annotated[
        int, typer.Option(help="Held-out sequences per material and speed (12 frames each).")
    ] = 8,
    seed: int = 1000,
) -> None:
    """Sheet edge/corner detection per material: recall, AP50, AP50-95 (paper Table V)."""
    from rotipbot.experiments.edges import plot_edges, run_edges_bench
    from rotipbot.experiments.provenance import write_result
    from rotipbot.tactile import load_optics

    m, optics = _run(load_calibration, calibration), _run(load_optics, calibration)
    result = run_edges_bench(
        m,
        optics,
        _detector(model, m, optics),
        sequences=sequences,
        seed=seed,
        progress=_progress("rendering + detecting"),
    )
    json_path, png_path = write_result(out / "edges.json", result), plot_edges(result, out / "edges.png")
    table = _table(
        "Edge detection on held-out feeding frames (paper in brackets)",
        "material",
        "frames",
        "recall",
        "AP50",
        "AP50-95",
    )
    for mat, r in result["materials"].items():
        p = r["paper"]
        table.add_row(
            mat,
            str(r["frames"]),
            f"{r['recall']:.3f} ({p['recall']})",
            f"{r['ap50']:.3f} ({p['ap50']})",
            f"{r['ap50_95']:.3f} ({p['ap50_95']})",
        )
        for cls, c in [*r["classes"].items(), ("edge or corner (one class)", r["boundary"])]:
            table.add_row(f"  {cls}", "", f"{c['recall']:.3f}", f"{c['ap50']:.3f}", f"{c['ap50_95']:.3f}")
    console.print(table)
    console.print(f"wrote {json_path} and {png_path}")


@bench.command("sheet-ends")
def bench_sheet_ends(
    out: OutDir = Path("results/sheet-ends"),
    data_dir: Annotated[Path, typer.Option("--data", help="Dataset from `rotipbot data feeding`.")] = Path(
        "results/data/feeding"
    ),
    edges: Annotated[
        list[Path] | None,
        typer.Option(
            help="Sheet-end finders to compare, each behind the contact segmenter: a segmenter with an edge channel "
            "(whole frame or a window around the contact) or a YOLO11 detector; repeat for several; default: the "
            "shipped perception's, and models/baselines/edges.onnx where this checkout has it."
        ),
    ] = None,
    segmenter: Annotated[
        Path | None, typer.Option(help="Contact segmenter in front of them; default: the shipped one.")
    ] = None,
    limit: int | None = None,
) -> None:
    """Sheet ends per held-out frame of simulated feeding: recall, precision and ms per frame of each finder."""
    from rotipbot.experiments.edges import plot_sheet_ends, run_sheet_end_bench
    from rotipbot.experiments.provenance import write_result

    paths: list[Path | None] = (
        list(edges) if edges else [None, *([BASELINE_EDGES] if BASELINE_EDGES.is_file() else [])]
    )
    finders = {}
    for path in paths:
        find, label = _edge_finder(path, segmenter)
        finders[f"{path or 'shipped'}: {label}"] = find  # two models of one kind stay apart
    result = _run(run_sheet_end_bench, data_dir, finders, limit, progress=_progress("finders"))
    json_path, png_path = (
        write_result(out / "sheet_ends.json", result),
        plot_sheet_ends(result, out / "sheet_ends.png"),
    )
    table = _table(
        f"Sheet ends on {result['frames']} held-out frames",
        "finder",
        "recall",
        "precision",
        "ms/frame",
        "per material (recall/precision)",
    )
    for label, r in result["finders"].items():
        per = ", ".join(f"{m} {v['recall']:.2f}/{v['precision']:.2f}" for m, v in r["materials"].items())
        table.add_row(
            label,
            f"{r['all']['recall']:.2f}",
            f"{r['all']['precision']:.2f}",
            f"{r['ms_per_frame']:.1f}",
            per,
        )
    console.print(table)
    console.print(f"wrote {json_path}, {png_path}")


def _counting_finder(edges: Path | None, model, optics):
    """The perception in the loop on rendered frames, against the rendered sensor's no-contact frame."""
    from rotipbot.tactile import TactileRenderer

    find = _edge_finder(edges)[0]
    reference = TactileRenderer(model, optics).reference(np.random.default_rng(0))
    return lambda img: find(img, reference)


@bench.command("counting")
def bench_counting(
    out: OutDir = Path("results/counting"),
    calibration: CalibrationOpt = DEFAULT_SENSOR,
    model: Annotated[
        Path | None,
        typer.Option(
            help="A sheet-end finder to count with, behind the shipped contact segmenter (a segmenter with "
            "an edge channel or a YOLO11 detector); default: the shipped perception's."
        ),
    ] = None,
    sequences: Annotated[
        int, typer.Option(help="Complete feedings (1-4 sheets) per material and speed.")
    ] = 20,
    seed: int = 2000,
) -> None:
    """Tactile counting accuracy per material at the paper's speed (90 deg/s), 2x and 3x (Sec. V-C-2)."""
    from rotipbot.experiments.edges import plot_counting, run_counting_bench
    from rotipbot.experiments.provenance import write_result
    from rotipbot.tactile import load_optics

    m, optics = _run(load_calibration, calibration), _run(load_optics, calibration)
    result = run_counting_bench(
        m,
        optics,
        _counting_finder(model, m, optics),
        sequences=sequences,
        seed=seed,
        progress=_progress("feeding + counting"),
    )
    json_path, png_path = (
        write_result(out / "counting.json", result),
        plot_counting(result, out / "counting.png"),
    )
    speeds = [str(int(s)) for s in result["speeds_deg_s"]]
    table = _table(
        "Tactile counting: sequences counted exactly (per-sheet accuracy)",
        "material",
        *[f"{s} deg/s" for s in speeds],
        "paper (90 deg/s)",
    )
    for mat, by in result["materials"].items():
        table.add_row(
            mat,
            *[f"{100 * by[s]['accuracy']:.0f} % ({100 * by[s]['sheet_accuracy']:.0f} %)" for s in speeds],
            f"{100 * result['paper'][mat]:.0f} %",
        )
    console.print(table)
    console.print(f"wrote {json_path} and {png_path}")


def _share(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


@bench.command("count-replay")
def bench_count_replay(
    out: OutDir = Path("results/count-replay"),
    materials: Annotated[str, typer.Option(help="Comma-separated materials.")] = "printer,coated,plastic",
    seeds: Annotated[str, typer.Option(help="Comma-separated episode seeds, one feeding each.")] = "1,2",
    n_sheets: Annotated[int, typer.Option(help="Sheets in the stack.")] = 15,
    target: Annotated[int, typer.Option(help="Sheets each episode is to feed.")] = 10,
    workers: Annotated[int, typer.Option("--workers", "-j", help="Feedings recorded in parallel.")] = 2,
    steer: Annotated[
        str,
        typer.Option(
            help="The perception that steers the episodes: oracle (feeds to TARGET whatever the "
            "shipped models count) or learned (the episode as it runs in the loop, the oracle "
            "in its shadow)."
        ),
    ] = "oracle",
    conf: Annotated[
        str,
        typer.Option(
            help="Comma-separated scores the learned detector's edges must reach, one replay each (the "
            "oracle-steered recordings keep them down to 0.05): the detector's threshold chosen on them."
        ),
    ] = str(DETECTOR_CONF),
    edges: EdgesOpt = None,
    timestep: TimestepOpt = None,
) -> None:
    """The tactile counter on recorded feedings, at every target up to TARGET: one
    perception steers each episode, the other runs in its shadow on the same frames;
    feedings already in OUT/feedings are replayed without simulating them again."""
    from rotipbot.experiments.counter_replay import plot_counter_replay, record_code, run_counter_replay
    from rotipbot.experiments.provenance import write_result
    from rotipbot.sim.feed_records import FeedRecordConfig, record_feedings

    try:
        seed_list = tuple(int(s) for s in seeds.split(","))
    except ValueError:
        _fail(f"--seeds must be comma-separated integers, got {seeds!r}")
    try:
        confs = [float(c) for c in conf.split(",")]
    except ValueError:
        _fail(f"--conf must be comma-separated scores, got {conf!r}")
    for c in confs:  # before any feeding is recorded
        _run(check_score, c, "--conf")
    cfg = _run(
        FeedRecordConfig,
        materials=tuple(m.strip() for m in materials.split(",")),
        seeds=seed_list,
        n_sheets=n_sheets,
        target=target,
        edges=None if edges is None else str(edges),
        **({} if timestep is None else {"timestep": timestep}),
    )
    out.mkdir(parents=True, exist_ok=True)
    records = _run(
        record_feedings,
        out,
        cfg,
        workers=workers,
        progress=_progress("recording feedings"),
        steer=steer,
        code=record_code(steer, cfg.edges),
    )
    result = {
        "steer": steer,
        "edges": cfg.edges,  # None: the shipped sheet-end finder
        "replays": [_run(run_counter_replay, records, conf=c) for c in confs],
    }
    json_path, png_path = (
        write_result(out / "count-replay.json", result),
        plot_counter_replay(result, out / "count-replay.png"),
    )
    table = _table(
        f"Targets 1-{target} stopped on the right sheet ({steer}-steered feedings)",
        "material",
        "oracle",
        *[f"learned >= {c:g}" for c in confs],
        "episodes",
    )
    first = result["replays"][0]
    for mat, by in first["materials"].items():
        table.add_row(
            mat,
            f"{by['oracle']['exact']} of {by['oracle']['targets']}",
            *[
                f"{r['materials'][mat]['learned']['exact']} of {by['learned']['targets']}"
                for r in result["replays"]
            ],
            str(sum(e["material"] == mat for e in first["episodes"])),
        )
    console.print(table)
    recall = _table(
        "The learned sheet ends beside the oracle's: found at the counter's line / anywhere; false",
        "material",
        *[f"learned >= {c:g}" for c in confs],
    )
    for mat in first["materials"]:
        recall.add_row(
            mat,
            *[
                f"{_share(d['recall_at_line'])} / {_share(d['recall_all'])}; {_share(d['false_share'])}"
                for d in (r["detector"]["materials"][mat] for r in result["replays"])
            ],
        )
    console.print(recall)
    console.print(f"wrote {json_path} and {png_path}")
