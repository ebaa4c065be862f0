"""`rotipbot calibrate` and `rotipbot sensor`: a RoTip's calibration (Appendix D) and appearance."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from rotipbot.cli.common import (
    CalibrationOpt,
    OutDir,
    _fail,
    _run,
    calibrate_app,
    console,
    sensor,
)
from rotipbot.exceptions import CalibrationDataError
from rotipbot.sensor.calibration import (
    DEFAULT_SENSOR,
    load_calibration,
    save_calibration,
    shipped_sensors,
)


@calibrate_app.command("intrinsics")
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


@calibrate_app.command("offsets")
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


@calibrate_app.command("synthetic")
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


@calibrate_app.command("presses")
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


@calibrate_app.command("appearance")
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
