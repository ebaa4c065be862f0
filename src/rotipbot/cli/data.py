"""`rotipbot data`: tactile datasets with exact ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from rotipbot.cli.common import (
    CalibrationOpt,
    OutDir,
    TimestepOpt,
    _fail,
    _progress,
    _run,
    console,
    data_app,
)
from rotipbot.sensor.calibration import (
    DEFAULT_SENSOR,
    load_calibration,
)


@data_app.command("segmentation")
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


@data_app.command("feeding")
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


@data_app.command("edges")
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
    sim_sheets: Annotated[int, typer.Option(help="Sheets on the stand in each simulated feeding.")] = 6,
    sim_target: Annotated[int, typer.Option(help="Sheets each simulated feeding counts.")] = 4,
    workers: Annotated[int, typer.Option(help="Simulated feedings run in parallel.")] = 1,
    sim_every: Annotated[
        int, typer.Option(help="Keep every k-th frame of a simulated feeding in which the tip touches.")
    ] = 3,
    input_mode: Annotated[
        str,
        typer.Option(
            "--input",
            help="What the detector sees: rgb (the frame) or relative (its change against the no-contact frame).",
        ),
    ] = "rgb",
    seed: int = 0,
    timestep: TimestepOpt = None,
) -> None:
    """Sheet edge/corner frames during feeding with YOLO labels (printer, coated, plastic; 1x-3x speed);
    the simulated feedings resume."""
    from rotipbot.tactile.datasets import EdgeSetConfig, write_edge_set
    from rotipbot.tactile.optics import load_optics

    model, optics = _run(load_calibration, calibration), _run(load_optics, calibration)
    manifest = _run(
        write_edge_set,
        model,
        optics,
        out,
        _run(EdgeSetConfig, sequences=sequences, input_mode=input_mode, seed=seed),
        progress=_progress("rendering"),
    )
    if sim_episodes:
        from rotipbot.sim.edge_frames import SimEdgeSetConfig, write_sim_edge_set

        cfg = _run(
            SimEdgeSetConfig,
            episodes=sim_episodes,
            n_sheets=sim_sheets,
            target=sim_target,
            every=sim_every,
            input_mode=input_mode,
            seed=seed,
            **({} if timestep is None else {"timestep": timestep}),
        )
        manifest = _run(write_sim_edge_set, out, cfg, workers, progress=_progress("simulated feedings"))
    console.print(
        f"wrote {manifest['counts']['train']} training and {manifest['counts']['val']} validation frames to {out} (YOLO layout, data.yaml)"
    )
