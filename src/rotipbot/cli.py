"""The `rotipbot` command line: benchmarks, calibration and sensor inspection."""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import track
from rich.table import Table

from rotipbot.exceptions import CalibrationDataError, InvalidInputError, RotipbotError
from rotipbot.sensor.calibration import (
    DEFAULT_SENSOR,
    load_calibration,
    save_calibration,
    shipped_sensors,
)

app = typer.Typer(
    help="RoTipBot: thin, flexible object handling with rotatable tactile fingertips.", no_args_is_help=True
)
bench = typer.Typer(
    help="Reproduce the paper's measurements; each writes JSON and PNG into --out.", no_args_is_help=True
)
calibrate = typer.Typer(help="Calibrate a RoTip sensor (paper Appendix D).", no_args_is_help=True)
sensor = typer.Typer(help="Inspect sensor calibrations.", no_args_is_help=True)
sim = typer.Typer(help="The simulated cell (MuJoCo).", no_args_is_help=True)
data = typer.Typer(help="Write tactile datasets with exact ground truth.", no_args_is_help=True)
train = typer.Typer(
    help="Train the learned perception (needs the extra: pip install -e '.[train]').", no_args_is_help=True
)
robot = typer.Typer(
    help="A real cell (drivers need the extra: pip install -e '.[hardware]').", no_args_is_help=True
)
app.add_typer(bench, name="bench")
app.add_typer(calibrate, name="calibrate")
app.add_typer(sensor, name="sensor")
app.add_typer(sim, name="sim")
app.add_typer(data, name="data")
app.add_typer(train, name="train")
app.add_typer(robot, name="robot")
console = Console()

CalibrationOpt = Annotated[
    str, typer.Option("--calibration", "-c", help="Calibration file, sensor folder, or shipped sensor name.")
]


def _writable(path: Path) -> Path:
    """An output folder that exists and takes files, checked before any work starts."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".rotipbot-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise typer.BadParameter(f"cannot write into {path}: {exc.strerror or exc}") from exc
    return path


OutDir = Annotated[Path, typer.Option("--out", "-o", help="Output directory.", callback=_writable)]


def _fail(exc: Exception) -> None:
    console.print(
        f"[bold red]error:[/] {escape(str(exc))}"
    )  # a message's own brackets (".[train]") are text, not markup
    raise typer.Exit(code=2)


def _run(fn, *args, **kwargs):
    """Call ``fn``, turning the package's own errors into a message and exit code 2."""
    try:
        return fn(*args, **kwargs)
    except RotipbotError as exc:
        _fail(exc)


def _table(title: str, *columns: str) -> Table:
    table = Table(title=title)
    for col in columns:
        table.add_column(col)
    return table


def _progress(description: str):
    return lambda xs: track(xs, description=description, console=console)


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


@bench.command("sim-speed")
def bench_sim_speed(
    out: OutDir = Path("results/sim-speed"),
    seed: Annotated[int, typer.Option(help="Seed of the stack placement.")] = 0,
) -> None:
    """Real-time factor for 1/5/10/15-sheet stacks, a 10-sheet episode, reduced-vs-full fidelity."""
    from rotipbot.experiments.sim_speed import (
        SimSpeedConfig,
        run_sim_speed,
        write_sim_speed,
    )

    result = _run(run_sim_speed, SimSpeedConfig(seed=seed), progress=_progress("simulating"))
    json_path, png_path = write_sim_speed(result, out)
    table = _table("Simulation speed while feeding", "sheets", "real-time factor")
    for n, rtf in result["real_time_factor"].items():
        table.add_row(n, f"{rtf:.2f}")
    console.print(table)
    fid = result["fidelity"]
    times = result["episode_feed_times_s"]
    console.print(
        f"10-sheet feeding episode: {result['episode_sheets_fed']} sheets fed in {result['episode_sim_s']:.1f} s of rolling "
        f"({np.mean(times) if times else float('nan'):.2f} s per sheet), {result['episode_wall_s']:.1f} s wall (target <= 60 s)"
    )
    console.print(
        f"fidelity ({fid['scenario']}): the same sheets move in {fid['same_sheets_move']} of {fid['placements']}, "
        f"feed {fid['feed_mm_reduced']:.2f} +- {fid['feed_mm_std_reduced']:.2f} vs "
        f"{fid['feed_mm_full']:.2f} +- {fid['feed_mm_std_full']:.2f} mm, mean forces within "
        f"{100 * max(fid['force_rel_diff'].values()):.0f} % -> {'PASS' if fid['within_20_percent'] else 'FAIL'} (20 % criterion)"
    )
    console.print(f"wrote {json_path} and {png_path}")


@bench.command("squeeze")
def bench_squeeze(
    out: OutDir = Path("results/squeeze"),
    seed: Annotated[int, typer.Option(help="Seed of the stack placement.")] = 0,
) -> None:
    """Squeezing force by location and sheets fed in 5 s (paper Figs. 7-8, Appendix C)."""
    from rotipbot.experiments.squeeze import (
        LABELS,
        SqueezeConfig,
        run_squeeze,
        write_squeeze,
    )

    result = _run(run_squeeze, SqueezeConfig(seed=seed), progress=_progress("squeezing"))
    json_path, png_path = write_squeeze(result, out)
    table = _table(
        "Squeezing one sheet: force on the active tip (N), and sheets fed in 5 s",
        "location",
        "peak (sim)",
        "mean (sim)",
        "paper peak",
        "sheets fed",
    )
    for loc in result["max_force_n"]:
        table.add_row(
            LABELS[loc],
            f"{result['max_force_n'][loc]:.3f}",
            f"{result['mean_force_n'][loc]:.3f}",
            f"{result['paper_max_force_n'][loc]:.3f}",
            str(result["sheets_fed"][loc]),
        )
    console.print(table)
    console.print(
        f"paper ordering {' > '.join(result['paper_force_order'])}: peak "
        f"{'reproduced' if result['ordering_reproduced'] else 'NOT reproduced'}, "
        f"mean {'reproduced' if result['mean_ordering_reproduced'] else 'NOT reproduced'}"
    )
    console.print(f"wrote {json_path} and {png_path}")


@sim.command("record")
def sim_record(
    out: Annotated[Path, typer.Option("--out", "-o", help="Video file (.mp4 or .gif).")] = Path(
        "results/press-and-roll.gif"
    ),
    material: str = "printer",
    sheets: int = 5,
    roll_time: float = 4.0,
    tip: Annotated[str, typer.Option(help="rotip | rigid | tacrot")] = "rotip",
    camera: Annotated[str, typer.Option(help="side | wrist_rgbd")] = "side",
    seed: int = 0,
) -> None:
    """Record a scripted press-and-roll of the active tip."""
    from rotipbot.sim.cell import CellConfig, TipSpec
    from rotipbot.sim.record import record_press_and_roll

    info = _run(
        lambda: record_press_and_roll(
            CellConfig(material=material, n_sheets=sheets, tip=TipSpec(variant=tip), seed=seed),
            out,
            roll_time,
            camera,
        )
    )
    console.print(
        f"wrote {out}: {info['frames']} frames; top sheet's corner moved {info['top_edge_travel_mm']:.1f} mm, {info['sheets_fed']} sheets fed"
    )


@sim.command("tactile-strip")
def sim_tactile_strip(
    out: Annotated[Path, typer.Option("--out", "-o", help="PNG to write.")] = Path(
        "results/tactile_before_after.png"
    ),
    material: str = "printer",
    sheets: int = 6,
    seed: int = 0,
) -> None:
    """The active tip's image while feeding: rigid segments on a 4-px grid (top) vs the smooth sheet surface the sensor renders (bottom)."""
    from rotipbot.sim.cell import CellConfig
    from rotipbot.sim.record import tactile_before_after

    info = _run(lambda: tactile_before_after(CellConfig(material=material, n_sheets=sheets, seed=seed), out))
    console.print(f"wrote {out}: {info['frames']} moments")


@train.command("segmentation")
def train_segmentation_cmd(
    data_dirs: Annotated[
        list[Path],
        typer.Option(
            "--data",
            help="Dataset from `rotipbot data segmentation`, `data feeding` (which also labels the sheets' ends: "
            "the model then learns them too) or `calibrate presses`; repeat to train on several.",
        ),
    ] = [Path("results/data/segmentation")],
    out: Annotated[
        Path, typer.Option("--out", "-o", help="ONNX file to write (its card and weights go beside it).")
    ] = Path("results/models/segmentation.onnx"),
    arch: Annotated[
        str, typer.Option(help="segmentation-models-pytorch architecture (Unet, DeepLabV3Plus, ...).")
    ] = "Unet",
    encoder: str = "mobilenet_v2",
    encoder_depth: int = 4,
    input_mode: Annotated[
        str,
        typer.Option(
            "--input",
            help="relative (the frame against the sensor's no-contact frame) or rgb (the frame alone).",
        ),
    ] = "relative",
    input_hw: Annotated[str, typer.Option(help="Network input, HEIGHTxWIDTH.")] = "128x160",
    epochs: int = 12,
    batch_size: int = 16,
    optimizer: Annotated[
        str,
        typer.Option(
            help="adam (lr 1e-3, cosine) or sgd-paper (Appendix A: SGD, lr 1e-5, momentum 0.9, wd 5e-4)"
        ),
    ] = "adam",
    lr: float | None = None,
    limit: Annotated[int | None, typer.Option(help="Use only this many training images.")] = None,
    init: Annotated[
        str | None,
        typer.Option(
            help="Fine-tune this model (.onnx with its card and .npz weights; 'shipped': the package's) instead of training from scratch."
        ),
    ] = None,
    crop: Annotated[
        int | None,
        typer.Option(
            help="Look at a window of this many sensor pixels around the contact (seen at --input-hw, which must be "
            "square and divide it) instead of the whole frame: for sheet-end finders behind the contact segmenter."
        ),
    ] = None,
    seed: int = 0,
) -> None:
    """Contact (and sheet-end) segmentation (default: U-Net / MobileNetV2 on the relative change), exported to ONNX."""
    from rotipbot.perception.learned import (
        DEFAULT_ARCH,
        shipped_model,
        train_segmentation,
    )

    try:
        hw = tuple(int(v) for v in input_hw.lower().split("x"))
        assert len(hw) == 2 and min(hw) > 0
    except (ValueError, AssertionError):
        _fail(ValueError(f"--input-hw must be HEIGHTxWIDTH, e.g. 128x160; got {input_hw!r}"))
    start = shipped_model() if init == "shipped" else (Path(init) if init else None)
    if init == "shipped" and start is None:
        _fail(RotipbotError("no shipped segmentation model in this checkout to fine-tune"))
    smp_arch = {**DEFAULT_ARCH, "arch": arch, "encoder_name": encoder, "encoder_depth": encoder_depth}
    if arch != DEFAULT_ARCH["arch"] or encoder_depth != DEFAULT_ARCH["encoder_depth"]:
        smp_arch.pop("decoder_channels")  # the architecture's own default
    missing = [str(d) for d in data_dirs if not (d / "train").is_dir()]
    if missing:
        _fail(RotipbotError(f"no train/ split in {', '.join(missing)}: write the dataset first"))
    rep = _run(
        train_segmentation,
        data_dirs,
        out,
        smp_arch,
        input_mode,
        hw,
        epochs,
        batch_size,
        optimizer,
        lr,
        seed,
        limit=limit,
        init=start,
        crop=crop,
        progress=_progress("training"),
    )
    console.print(
        f"loss {rep['loss_first']:.4f} -> {rep['loss_last']:.4f} over {rep['train_images']} images "
        f"x {epochs} epochs in {rep['train_seconds']:.0f} s; wrote {out}"
    )


@train.command("edges")
def train_edges_cmd(
    data_dir: Annotated[Path, typer.Option("--data", help="Dataset from `rotipbot data edges`.")] = Path(
        "results/data/edges"
    ),
    out: Annotated[
        Path, typer.Option("--out", "-o", help="ONNX file to write (its card goes beside it).")
    ] = Path("results/models/edges.onnx"),
    epochs: int = 12,
    imgsz: int = 320,
    batch: int = 16,
    fraction: Annotated[float, typer.Option(help="Fraction of the training images to use.")] = 1.0,
    init: Annotated[
        Path | None,
        typer.Option(
            help="Go on from these weights (a .pt of an earlier run, or a detector's .onnx such as the shipped one) instead of from scratch."
        ),
    ] = None,
    workdir: Annotated[
        Path, typer.Option(help="Where ultralytics writes the run (weights/last.pt, results.csv).")
    ] = Path("results/train/edges"),
    seed: int = 0,
) -> None:
    """YOLO11n sheet edge/corner detector from yolo11n.yaml, fully offline, exported to ONNX."""
    from rotipbot.perception.edges import train_edges

    console.print(f"training YOLO11n for {epochs} epochs at {imgsz} px (ultralytics prints its own progress)")
    rep = _run(
        train_edges, data_dir, out, epochs, imgsz, batch, seed, workdir=workdir, fraction=fraction, init=init
    )
    console.print(f"trained in {rep['train_seconds']:.0f} s; wrote {out}")


BASELINE_RGB = Path(
    "models/baselines/segmentation-rgb.onnx"
)  # the former default: the frame alone, no reference
BASELINE_EDGES = Path(
    "models/baselines/edges.onnx"
)  # the former edge finder: YOLO11n boxes in a contact window


@bench.command("segmentation")
def bench_segmentation(
    out: OutDir = Path("results/segmentation"),
    data_dir: Annotated[
        Path, typer.Option("--data", help="Dataset from `rotipbot data segmentation`.")
    ] = Path("results/data/segmentation"),
    model: Annotated[
        list[Path] | None,
        typer.Option(
            help="ONNX model(s) to compare; default: the shipped one and, in a checkout, the RGB-only baseline."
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

    models = model or [m for m in [shipped_model(), BASELINE_RGB] if m is not None and m.is_file()]
    segs = [_run(OnnxSegmenter, m) for m in models]
    if real:
        from rotipbot._atomic import write_json
        from rotipbot.experiments.real_frames import (
            fetch_taxim,
            plot_real,
            run_real_bench,
        )
        from rotipbot.perception.segmentation import ClassicalSegmenter

        packs = _run(fetch_taxim, cache, download)
        named = {
            **{s.name + (" (shipped)" if m == shipped_model() else ""): s for s, m in zip(segs, models)},
            "classical (background difference)": ClassicalSegmenter(),
        }
        init = shipped_model() if adapt > 0 else None
        result = _run(
            run_real_bench, packs, named, init, adapt, adapt_epochs, seed, progress=_progress("sensors")
        )
        json_path, png_path = (
            write_json(out / "segmentation_real.json", result),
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

    result = _run(run_segmentation_bench, data_dir, segs, limit)
    json_path, png_path = write_segmentation(result, out)
    table = _table(
        f"Contact segmentation, {result['val_images']} held-out images", "segmenter", "mIoU (%)", "frames/s"
    )
    for r in result["rows"]:
        table.add_row(r["segmenter"], f"{100 * r['miou']:.2f}", f"{r['frames_per_second']:.0f}")
    console.print(table)
    console.print(f"paper: {result['paper']}; wrote {json_path} and {png_path}")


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
    from rotipbot._atomic import write_json
    from rotipbot.experiments.edges import plot_edges, run_edges_bench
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
    json_path, png_path = write_json(out / "edges.json", result), plot_edges(result, out / "edges.png")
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
    from rotipbot._atomic import write_json
    from rotipbot.experiments.edges import plot_sheet_ends, run_sheet_end_bench

    paths: list[Path | None] = (
        list(edges) if edges else [None, *([BASELINE_EDGES] if BASELINE_EDGES.is_file() else [])]
    )
    finders = {}
    for path in paths:
        find, label = _edge_finder(path, segmenter)
        finders[label] = find
    result = _run(run_sheet_end_bench, data_dir, finders, limit, progress=_progress("finders"))
    json_path, png_path = (
        write_json(out / "sheet_ends.json", result),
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
            help="A sheet-end finder to count with, behind the shipped contact segmenter (a segmenter with an edge channel or a YOLO11 detector); default: the shipped perception's."
        ),
    ] = None,
    sequences: Annotated[
        int, typer.Option(help="Complete feedings (1-4 sheets) per material and speed.")
    ] = 20,
    seed: int = 2000,
) -> None:
    """Tactile counting accuracy per material at the paper's speed (90 deg/s), 2x and 3x (Sec. V-C-2)."""
    from rotipbot._atomic import write_json
    from rotipbot.experiments.edges import plot_counting, run_counting_bench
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
        write_json(out / "counting.json", result),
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


Workers = Annotated[
    int,
    typer.Option(
        "--workers",
        "-j",
        help="Episodes run in this many local processes (results are identical); default: one per core.",
    ),
]
DEFAULT_WORKERS = max(1, min(4, os.cpu_count() or 1))
Quick = Annotated[
    bool, typer.Option("--quick", help="Fewer, shorter episodes (the bench all --quick budget).")
]
Stored = Annotated[
    bool,
    typer.Option(
        "--stored",
        help="Run nothing: summarise the episodes already stored in OUT/episodes (a look at a long bench in progress).",
    ),
]
Backend = Annotated[
    str,
    typer.Option(
        "--backend",
        help="local (processes on this machine) or ray (the cluster RAY_ADDRESS names; needs the cluster extra).",
    ),
]


PerceptionOpt = Annotated[
    str | None,
    typer.Option(
        help="Tactile perception in the loop: oracle (the simulator's ground truth, the upper bound; the "
        "default), learned (the shipped models on the rendered images) or learned-contact (learned "
        "contact, oracle edges)."
    ),
]


def _check_perception(name: str | None) -> str:
    from rotipbot.sim.episode import DEFAULT_PERCEPTION, PERCEPTIONS

    if name is None:
        return DEFAULT_PERCEPTION
    if name not in PERCEPTIONS:
        raise typer.BadParameter(f"--perception must be one of {', '.join(PERCEPTIONS)}, got {name!r}")
    return name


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
) -> dict | None:
    """Run one system bench's episodes (resuming from DIR/episodes) and write DIR/<name>.json;
    ``stored``: run nothing, summarise the episodes already in DIR/episodes (none there: an
    error, or with ``missing_ok`` None)."""
    from rotipbot._atomic import write_atomic, write_json
    from rotipbot.experiments import system

    if name != "perception" or perception is not None:  # the perception bench runs all three by default
        perception = _check_perception(perception)
    jobs = getattr(system, f"{name}_jobs")(quick, seed, perception)
    n_jobs = len(jobs)
    if stored:
        jobs = system.stored_jobs(jobs, out)
        if not jobs:
            if missing_ok:
                console.print(f"{name}: no stored episodes in {out / 'episodes'}, left out of the report")
                return None
            raise InvalidInputError(f"no stored episodes of bench {name} in {out / 'episodes'}")
    results = system.run_jobs(
        jobs, out, workers, progress=_progress(f"{name}: {len(jobs)} episodes"), backend=backend
    )
    summary = getattr(system, f"summarise_{name}")(jobs, results)
    if name == "perception" and not stored:
        from rotipbot.experiments.perception_cost import perception_cost

        summary["cost"] = perception_cost()
    from rotipbot.experiments.provenance import environment

    summary.update(
        environment=environment(),
        quick=quick,
        seed=seed,
        perception_mode=("all three" if perception is None else f"oracle and {perception}")
        if name == "perception"
        else perception,
        wall_s=sum(r.get("wall_s", 0.0) for r in results),
        episodes_stored=len(jobs),
        episodes_total=n_jobs,
    )
    write_json(out / f"{name}.json", summary)
    getattr(system, f"plot_{name}")(summary, out / f"{name}.png")
    report = system.markdown_report({name: summary})
    write_atomic(out / f"{name}.md", lambda p: p.write_text(report))
    console.print(report)
    console.print(f"wrote {out / (name + '.json')}, {out / (name + '.md')} and {out / (name + '.png')}")
    return summary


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


@bench.command("all")
def bench_all(
    out: OutDir = Path("results/all"),
    quick: Quick = False,
    workers: Workers = DEFAULT_WORKERS,
    backend: Backend = "local",
    seed: int = 0,
    stored: Stored = False,
    perception: PerceptionOpt = None,
) -> None:
    """Every system bench, then one Markdown report beside the paper's numbers (``--stored``:
    the report of what the benches under OUT have stored so far, running nothing)."""
    import time

    from rotipbot._atomic import write_atomic
    from rotipbot.experiments.system import markdown_report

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
        )
        for n in ("contact", "feeding", "grasp", "ablation", "fabrics")
    }
    sections = {n: r for n, r in runs.items() if r is not None}
    figures = "".join(f"![{n}]({n}/{n}.png)\n" for n in sections)
    done = (
        "Summarised from the stored episodes, nothing run"
        if stored
        else f"Total wall time: {time.perf_counter() - t0:.0f} s"
    )
    report = (
        markdown_report(sections)
        + f"\n{done} ({'--quick' if quick else 'full'}, {workers} worker(s)).\n\n## Figures\n\n{figures}"
    )
    write_atomic(out / "report.md", lambda p: p.write_text(report))
    console.print(f"wrote {out / 'report.md'}")


@app.command("demo")
def demo(
    out: OutDir = Path("results/demo"),
    sheets: int = 10,
    material: str = "printer",
    tilt: Annotated[float, typer.Option(help="Stand tilt (deg).")] = 0.0,
    seed: int = 0,
    log: Annotated[
        bool,
        typer.Option(
            "--log/--no-log",
            help="Also write every stream and command to DIR/episode.mcap (open in Foxglove; needs the log extra).",
        ),
    ] = False,
    perception: PerceptionOpt = None,
) -> None:
    """One full simulated episode: vision, tactile adjustment, counted feeding, grasp; video + report."""
    from rotipbot.experiments.demo import run_demo
    from rotipbot.sim.episode import EpisodeConfig

    def show(e: dict) -> None:
        extra = {k: v for k, v in e.items() if k not in ("t", "phase", "what")}
        console.print(
            f"[dim]{e['t']:6.2f} s[/] [bold]{e['phase']:8s}[/] {e['what']} {extra if extra else ''}"
        )

    perception = _check_perception(perception)
    console.print(
        f"episode: {sheets} {material} sheets at {tilt} deg, target {sheets}, perception {perception} (simulated time; wall time is longer)"
    )
    res = _run(
        run_demo,
        out,
        EpisodeConfig(
            material=material,
            n_sheets=sheets,
            target=sheets,
            stand_tilt_deg=tilt,
            seed=seed,
            perception=perception,
        ),
        show,
        log,
    )
    status = (
        f"[red]aborted in {res['aborted']['phase']}: {res['aborted']['reason']}[/]"
        if res["aborted"]
        else "[green]completed[/]"
    )
    console.print(
        f"{status}: counted {res['counted']}, grasped {res['grasped']} -> SR "
        f"{res['success_rate']:.2f}, {res['ppm']:.1f} pages/min over {res['robot_time_s']:.1f} s "
        f"robot time ({res['wall_s']:.0f} s wall)"
    )
    console.print(f"wrote {out / 'report.md'}, {', '.join(res['files'].values())}")


@data.command("segmentation")
def data_segmentation(
    out: OutDir = Path("results/data/segmentation"),
    calibration: CalibrationOpt = DEFAULT_SENSOR,
    base_images: int = 600,
    augmentations: int = 5,
    randomise: Annotated[
        bool,
        typer.Option(
            help="Draw optics and camera effects around the sensor's (tactile.randomise.Randomisation); --no-randomise: its own optics only."
        ),
    ] = True,
    seed: int = 0,
) -> None:
    """Contact-segmentation frames, their no-contact frames and PNG masks (Appendix A), split 70:30."""
    from rotipbot.tactile.datasets import SegmentationSetConfig, write_segmentation_set
    from rotipbot.tactile.optics import load_optics
    from rotipbot.tactile.randomise import Randomisation

    if base_images < 1 or augmentations < 1:
        _fail(
            ValueError(
                f"--base-images and --augmentations must be at least 1, got {base_images} and {augmentations}"
            )
        )
    model, optics = _run(load_calibration, calibration), _run(load_optics, calibration)
    cfg = SegmentationSetConfig(
        base_images=base_images,
        augmentations=augmentations,
        randomisation=Randomisation() if randomise else None,
        seed=seed,
    )
    manifest = _run(write_segmentation_set, model, optics, out, cfg, progress=_progress("rendering"))
    console.print(
        f"wrote {manifest['counts']['train']} training and {manifest['counts']['val']} validation images to {out}"
    )


@data.command("feeding")
def data_feeding(
    out: OutDir = Path("results/data/feeding"),
    episodes: Annotated[
        int, typer.Option(help="Simulated episodes per material, speed and stand angle.")
    ] = 1,
    looks: Annotated[
        int, typer.Option(help="Renders per frame: the sensor's own optics, then optics drawn around them.")
    ] = 2,
    every: Annotated[int, typer.Option(help="Keep every k-th frame that touches.")] = 2,
    workers: Annotated[int, typer.Option(help="Episodes simulated in parallel.")] = 1,
    seed: int = 0,
) -> None:
    """The active tip's frames while simulated episodes feed sheets, with contact and sheet-end masks
    from the sheets' geometry (printer, coated, plastic, cotton, denim; 90 and 180 deg/s; 0 and 60 deg); resumes."""
    from rotipbot.sim.edge_frames import FeedingSetConfig, write_feeding_set

    cfg = _run(FeedingSetConfig, episodes=episodes, looks=looks, every=every, seed=seed)
    manifest = _run(write_feeding_set, out, cfg, workers, progress=_progress("simulated feedings"))
    console.print(
        f"wrote {manifest['counts']['train']} training and {manifest['counts']['val']} validation frames to {out}"
    )


@data.command("edges")
def data_edges(
    out: OutDir = Path("results/data/edges"),
    calibration: CalibrationOpt = DEFAULT_SENSOR,
    sequences: int = 12,
    sim_episodes: Annotated[
        int,
        typer.Option(
            help="Also record the active tip in this many simulated feedings per material and speed (sim_* frames)."
        ),
    ] = 0,
    seed: int = 0,
) -> None:
    """Sheet edge/corner frames during feeding with YOLO labels (printer, coated, plastic; 1x-3x speed)."""
    from rotipbot.tactile.datasets import EdgeSetConfig, write_edge_set
    from rotipbot.tactile.optics import load_optics

    model, optics = _run(load_calibration, calibration), _run(load_optics, calibration)
    manifest = _run(
        write_edge_set,
        model,
        optics,
        out,
        EdgeSetConfig(sequences=sequences, seed=seed),
        progress=_progress("rendering"),
    )
    if sim_episodes:
        from rotipbot.sim.edge_frames import SimEdgeSetConfig, write_sim_edge_set

        manifest = _run(
            write_sim_edge_set,
            out,
            SimEdgeSetConfig(episodes=sim_episodes, seed=seed),
            progress=_progress("simulated feedings"),
        )
    console.print(
        f"wrote {manifest['counts']['train']} training and {manifest['counts']['val']} validation frames to {out} (YOLO layout, data.yaml)"
    )


@calibrate.command("intrinsics")
def calibrate_intrinsics_cmd(
    images: Annotated[Path, typer.Argument(help="Folder of checkerboard images (PNG/JPG).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Calibration file to write.")],
    base: Annotated[
        str, typer.Option(help="Calibration whose membrane parameters are kept.")
    ] = DEFAULT_SENSOR,
    square_mm: Annotated[float, typer.Option(help="Checkerboard square side in mm.")] = 3.0,
    pattern: Annotated[str, typer.Option(help="Inner corners, COLSxROWS.")] = "7x8",
) -> None:
    """Camera intrinsics from checkerboard views (OpenCV)."""
    import cv2

    from rotipbot.calibration.sensor import calibrate_intrinsics

    try:
        cols, rows = (int(v) for v in pattern.lower().split("x"))
    except ValueError:
        _fail(ValueError(f"--pattern must look like 7x8, got {pattern!r}"))
    files = sorted(p for p in images.glob("*") if p.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp"))
    imgs = [cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in files]
    unreadable = [f.name for f, img in zip(files, imgs) if img is None]
    if unreadable:
        _fail(CalibrationDataError(f"cannot read images: {', '.join(unreadable)}"))
    model = _run(load_calibration, base)
    res = _run(calibrate_intrinsics, imgs, (cols, rows), square_mm / 1000.0)
    save_calibration(
        replace(model, intrinsics=res.intrinsics),
        out,
        notes=f"intrinsics from {res.views_used} checkerboard views of {images}",
    )
    i = res.intrinsics
    console.print(
        f"fx={i.fx:.2f} fy={i.fy:.2f} cx={i.cx:.2f} cy={i.cy:.2f}  reprojection rms "
        f"{res.rms_px:.3f} px, {res.views_used} views used, {res.views_rejected} rejected"
    )
    console.print(f"wrote {out}")


@calibrate.command("offsets")
def calibrate_offsets_cmd(
    manifest: Annotated[
        Path, typer.Argument(help="offsets manifest.json (vertical masks, tilted masks + known normals).")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Calibration file to write.")],
    base: Annotated[
        str, typer.Option(help="Calibration to start from (its intrinsics are kept).")
    ] = DEFAULT_SENSOR,
) -> None:
    """Membrane offsets (ox, oy, oz) from flat contacts: vertical and tilted +-45 deg."""
    from rotipbot.calibration.sensor import calibrate_offsets, load_offset_data

    model = _run(load_calibration, base)
    vertical, tilted = _run(load_offset_data, manifest)
    res = _run(calibrate_offsets, model, vertical, tilted)
    save_calibration(res.model, out, notes=f"offsets from {manifest}")
    o = np.array(res.model.membrane.offset) * 1e3
    console.print(f"offset (mm): ox={o[0]:.3f} oy={o[1]:.3f} oz={o[2]:.3f}")
    console.print(
        f"contact-centre error (mm): {max(res.initial_centre_errors_mm):.3f} -> {max(res.centre_errors_mm):.3f} (max)"
    )
    console.print(
        f"tilted-plane error (deg): {max(res.initial_normal_errors_deg):.3f} -> {max(res.normal_errors_deg):.3f} (max)"
    )
    console.print(f"wrote {out}")


@calibrate.command("synthetic")
def calibrate_synthetic_cmd(
    out: OutDir = Path("results/calibration-set"),
    offset_mm: Annotated[tuple[float, float, float], typer.Option(help="True (ox, oy, oz) in mm.")] = (
        0.4,
        -0.3,
        22.6,
    ),
    focal_px: Annotated[tuple[float, float], typer.Option(help="True (fx, fy).")] = (246.0, 238.0),
    seed: int = 0,
) -> None:
    """Write a synthetic calibration set of a known sensor, to try the calibration commands on."""
    from rotipbot.sensor.synthetic import calibration_set, write_calibration_set

    nominal = load_calibration(DEFAULT_SENSOR)
    truth = replace(nominal.with_offset(np.array(offset_mm) / 1000.0), name="synthetic_truth")
    truth = replace(truth, intrinsics=replace(truth.intrinsics, fx=focal_px[0], fy=focal_px[1]))
    manifest = write_calibration_set(calibration_set(truth, np.random.default_rng(seed)), truth, out)
    console.print(f"wrote {out}/checkerboard/*.png, {manifest} and the ground truth {out}/truth.json")


@calibrate.command("presses")
def calibrate_presses_cmd(
    manifest: Annotated[
        Path,
        typer.Argument(
            help="Press manifest (JSON): the free tip's frame and each press's image, normal_C and depth_m; see rotipbot.calibration.presses."
        ),
    ],
    out: OutDir = Path("results/data/presses"),
    calibration: CalibrationOpt = DEFAULT_SENSOR,
    augmentations: int = 8,
    seed: int = 0,
) -> None:
    """Label a real sensor's calibration presses with their exact contact masks (sensor model), for `train segmentation --init shipped`."""
    from rotipbot.calibration.presses import press_masks, write_labelled_set

    model = _run(load_calibration, calibration)
    reference, frames, masks = _run(press_masks, model, manifest)
    info = _run(
        write_labelled_set, out, reference, frames, masks, augmentations, seed, f"presses of {manifest}"
    )
    console.print(
        f"labelled {len(frames)} presses ({info['counts']['train']} images with augmentation) in "
        f"{out}; next: rotipbot train segmentation --init shipped --data {out} --epochs 15"
    )


@calibrate.command("appearance")
def calibrate_appearance_cmd(
    manifest: Annotated[
        Path,
        typer.Argument(
            help="Press manifest (JSON, as for `calibrate presses`): the free tip's frame and a few presses of known geometry."
        ),
    ],
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            "-o",
            help="Sensor folder to write: calibration.json (copied) and the fitted optics.json.",
        ),
    ],
    calibration: CalibrationOpt = DEFAULT_SENSOR,
) -> None:
    """Fit the renderer's optics (LEDs, shading, elastomer colour, vignetting, exposure) to a real sensor's frames."""
    from rotipbot.calibration.appearance import fit_appearance
    from rotipbot.calibration.presses import read_press_manifest
    from rotipbot.sensor.calibration import save_calibration
    from rotipbot.tactile.optics import load_optics, save_optics

    model, base = _run(load_calibration, calibration), _run(load_optics, calibration)
    reference, presses = _run(read_press_manifest, model, manifest)
    console.print(
        f"fitting the optics of {calibration} to {len(presses)} presses and the free frame (about half a minute)"
    )
    fit = _run(fit_appearance, model, base, reference, presses)
    save_calibration(
        model, out / "calibration.json", notes=f"geometry of {calibration}; optics fitted to {manifest}"
    )
    path = save_optics(
        fit.optics,
        out,
        notes=f"fitted to {manifest}: rms {fit.rms_before:.1f} -> {fit.rms_after:.1f} grey levels over {fit.evaluations} renders",
    )
    console.print(
        f"rms {fit.rms_before:.1f} -> {fit.rms_after:.1f} grey levels; wrote {path}; render "
        f"training data for it with: rotipbot data segmentation --calibration {out}"
    )


@robot.command("check")
def robot_check(
    cell: Annotated[
        Path,
        typer.Option(
            "--cell", help="Cell file (JSON): each device's driver and settings; see rotipbot.hardware.cell."
        ),
    ],
) -> None:
    """Connect to each device of a cell, read it once, release it, and say what works."""
    from rotipbot.hardware.cell import check_cell, load_cell

    rows = _run(check_cell, _run(load_cell, cell))
    table = _table(f"Cell {cell}", "device", "status", "detail")
    for r in rows:
        colour = {"ok": "green", "missing": "yellow"}.get(r["status"], "red")
        table.add_row(r["device"], f"[{colour}]{r['status']}[/]", escape(r["detail"]))
    console.print(table)
    if any(r["status"] != "ok" for r in rows):
        raise typer.Exit(code=1)


@sensor.command("info")
def sensor_info(calibration: CalibrationOpt = DEFAULT_SENSOR) -> None:
    """Print a calibration's parameters."""
    m = _run(load_calibration, calibration)
    i, mem = m.intrinsics, m.membrane
    console.print(f"[bold]{m.name}[/]  (shipped sensors: {', '.join(shipped_sensors())})")
    console.print(
        f"image {i.width}x{i.height}, fx={i.fx} fy={i.fy} cx={i.cx} cy={i.cy}, distortion {list(i.distortion)}"
    )
    o = np.array(mem.offset) * 1e3
    console.print(
        f"membrane r={mem.radius * 1e3:.2f} mm, cylinder {mem.cylinder_length * 1e3:.2f} mm, offset ({o[0]:.3f}, {o[1]:.3f}, {o[2]:.3f}) mm"
    )


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
