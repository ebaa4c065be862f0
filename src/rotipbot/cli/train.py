"""`rotipbot train`: the learned perception (needs the train extra)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from rotipbot.cli.common import (
    COLOUR_MIXED,
    _fail,
    _progress,
    _run,
    console,
    train_app,
)
from rotipbot.exceptions import RotipbotError


@train_app.command("segmentation")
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
            help="Fine-tune this model (.onnx with its card and .npz weights; 'shipped': the package's; 'colour-mixed': the "
            "checkout's model for sensors never rendered, the better start for another sensor) instead of training from scratch."
        ),
    ] = None,
    crop: Annotated[
        int | None,
        typer.Option(
            help="Look at a window of this many sensor pixels around the contact (seen at --input-hw, which must be "
            "square and divide it) instead of the whole frame: for sheet-end finders behind the contact segmenter."
        ),
    ] = None,
    colour_mix: Annotated[
        bool,
        typer.Option(
            "--colour-mix",
            help="Mix each sample's relative change across colour channels (random orthogonal matrix and gains) "
            "and flip it: a model for sensors whose LEDs light contacts in other colours.",
        ),
    ] = False,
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
    named = {"shipped": shipped_model(), "colour-mixed": COLOUR_MIXED if COLOUR_MIXED.is_file() else None}
    start = named[init] if init in named else (Path(init) if init else None)
    if init in named and start is None:
        _fail(RotipbotError(f"no {init} segmentation model in this checkout to fine-tune"))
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
        colour_mix=colour_mix,
        progress=_progress("training"),
    )
    console.print(
        f"loss {rep['loss_first']:.4f} -> {rep['loss_last']:.4f} over {rep['train_images']} images "
        f"x {epochs} epochs in {rep['train_seconds']:.0f} s; wrote {out}"
    )


@train_app.command("edges")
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
    warmup_epochs: Annotated[
        float, typer.Option(help="Epochs over which the learning rate ramps up (ultralytics' default 3).")
    ] = 3.0,
    seed: int = 0,
) -> None:
    """YOLO11n sheet edge/corner detector from yolo11n.yaml, fully offline, exported to ONNX."""
    from rotipbot.perception.edges import train_edges

    console.print(f"training YOLO11n for {epochs} epochs at {imgsz} px (ultralytics prints its own progress)")
    rep = _run(
        train_edges,
        data_dir,
        out,
        epochs,
        imgsz,
        batch,
        seed,
        workdir=workdir,
        fraction=fraction,
        init=init,
        warmup_epochs=warmup_epochs,
    )
    console.print(f"trained in {rep['train_seconds']:.0f} s; wrote {out}")
