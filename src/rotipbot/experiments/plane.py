"""Plane-estimation sweep of paper Sec. V-B-1 / Fig. 9, with geometric contact masks.

The end-effector is tilted about its x-axis from -45 to 45 deg in 1-deg steps and a tip
is pressed into a horizontal table (ground-truth normal (0, 0, 1) in the world). Each
contact mask is computed from the sensor geometry and then degraded like a real
segmentation (boundary jitter, spurious blobs, partial occlusion); the tip's spin angle
advances by an irrational step so the sweep covers many unrestricted turns.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rotipbot.experiments.figures import pyplot, save_figure
from rotipbot.experiments.paper import PAPER_MEAN_ERROR_DEG
from rotipbot.experiments.provenance import write_result
from rotipbot.geometry import angle_between, rotation_about, se3
from rotipbot.perception import estimate_contact_plane
from rotipbot.perception.segmentation import ClassicalSegmenter
from rotipbot.sensor.model import RoTipModel
from rotipbot.sensor.mount import FingerMount
from rotipbot.sensor.synthetic import MaskImperfections, perturb_mask, plane_press_mask
from rotipbot.tactile import scenes
from rotipbot.tactile.optics import Optics
from rotipbot.tactile.render import TactileRenderer


@dataclass(frozen=True)
class PlaneSweepConfig:
    angles_deg: tuple[float, ...] = tuple(float(a) for a in range(-45, 46))
    spin_step_deg: float = 137.508  # golden angle: spins spread evenly over many turns
    depth_range_m: tuple[float, float] = (0.001, 0.0025)
    imperfections: MaskImperfections = field(default_factory=MaskImperfections)
    finger_position_m: tuple[float, float, float] = (0.02, 0.0, 0.0)
    seed: int = 0
    timing_repeats: int = 5


@dataclass(frozen=True)
class PlanePose:
    angle_deg: float
    spin_rad: float
    T_W_E: np.ndarray
    mask: np.ndarray  # what the segmenter would give: degraded geometry, or a segmented rendering
    image: np.ndarray | None = None  # the rendered tactile frame (source "images")


def sweep_poses(
    model: RoTipModel, cfg: PlaneSweepConfig, renderer: TactileRenderer | None = None
) -> list[PlanePose]:
    """The sweep's contacts; with a renderer they are tactile images instead of degraded masks."""
    rng = np.random.default_rng(cfg.seed)
    mount = FingerMount.at(cfg.finger_position_m)
    up = np.array([0.0, 0.0, 1.0])
    poses = []
    for i, ang in enumerate(cfg.angles_deg):
        spin = np.radians(cfg.spin_step_deg) * i
        T_W_E = se3.make(rotation_about("x", np.pi) @ rotation_about("x", np.radians(ang)))
        n_C = (T_W_E[:3, :3] @ mount.T_E_C(model, spin)[:3, :3]).T @ up
        depth = rng.uniform(*cfg.depth_range_m)
        if renderer is None:
            poses.append(
                PlanePose(
                    ang,
                    spin,
                    T_W_E,
                    perturb_mask(plane_press_mask(model, n_C, depth), rng, cfg.imperfections),
                )
            )
        else:
            frame = renderer.render(scenes.press(model, n_C, depth, scenes.flat()).depth, rng=rng)
            poses.append(PlanePose(ang, spin, T_W_E, frame.mask, frame.image))
    return poses


def estimate_world_normal(
    model: RoTipModel,
    mount: FingerMount,
    pose: PlanePose,
    rng: np.random.Generator,
    segment: Callable[[np.ndarray], np.ndarray] | None = None,
) -> np.ndarray:
    """The tactile pipeline end to end: (image -> mask ->) camera-frame plane -> end-effector -> world."""
    mask = pose.mask if segment is None else segment(pose.image)
    n_C = estimate_contact_plane(mask, model, rng).normal
    return pose.T_W_E[:3, :3] @ mount.direction_to_ee(n_C, pose.spin_rad)


def run_plane_sweep(
    model: RoTipModel,
    cfg: PlaneSweepConfig = PlaneSweepConfig(),
    progress: Callable[[Iterable[Any]], Iterable[Any]] = lambda x: x,
    optics: Optics | None = None,
    segmenter: Callable[[np.ndarray, np.ndarray | None], np.ndarray] | None = None,
    segmenter_name: str = "classical (background difference)",
) -> dict[str, Any]:
    """The sweep from degraded geometric masks, or (with ``optics``) from rendered tactile images
    segmented by ``segmenter`` (default: the classical baseline); ``frames_per_second`` times
    everything after the sensor."""
    mount = FingerMount.at(cfg.finger_position_m)
    renderer = None if optics is None else TactileRenderer(model, optics)
    t0 = time.perf_counter()
    poses = sweep_poses(model, cfg, renderer)
    render_fps = len(poses) / (time.perf_counter() - t0) if renderer else None
    segment = None
    if renderer is not None:
        reference, seg = (
            renderer.reference(np.random.default_rng(cfg.seed)),
            segmenter or ClassicalSegmenter(),
        )
        segment = lambda image: seg(image, reference)  # noqa: E731
    rng = np.random.default_rng(cfg.seed + 1)
    normals = np.array([estimate_world_normal(model, mount, p, rng, segment) for p in progress(poses)])
    errors = np.degrees([angle_between(n, [0.0, 0.0, 1.0]) for n in normals])
    t0 = time.perf_counter()
    for _ in range(cfg.timing_repeats):
        for p in poses:
            estimate_world_normal(model, mount, p, rng, segment)
    fps = cfg.timing_repeats * len(poses) / (time.perf_counter() - t0)
    extra = (
        {}
        if renderer is None
        else {
            "segmenter": segmenter_name if segmenter is not None else "classical (background difference)",
            "render_frames_per_second": render_fps,
        }
    )
    return {
        **extra,
        "source": "geometry" if renderer is None else "images",
        "sensor": model.name,
        "angles_deg": list(cfg.angles_deg),
        "spin_deg": [float(np.degrees(p.spin_rad)) for p in poses],
        "errors_deg": errors.tolist(),
        "estimated_normals": normals.tolist(),
        "mean_error_deg": float(errors.mean()),
        "median_error_deg": float(np.median(errors)),
        "max_error_deg": float(errors.max()),
        "frames_per_second": float(fps),
        "paper_mean_error_deg": PAPER_MEAN_ERROR_DEG,
        "config": asdict(cfg),
    }


def plot_plane_sweep(result: dict[str, Any], path: Path) -> Path:
    """Fig. 9 style: estimated normals (top view of the unit sphere) and error per angle."""
    plt = pyplot()
    n = np.array(result["estimated_normals"])
    ang = np.array(result["angles_deg"])
    err = np.array(result["errors_deg"])
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(11, 4.5))
    sc = a0.scatter(n[:, 0], n[:, 1], c=ang, cmap="coolwarm", s=18)
    a0.scatter([0], [0], marker="+", s=200, c="k", label="ground truth (0, 0, 1)")
    lim = max(0.05, float(np.abs(n[:, :2]).max()) * 1.2)
    a0.set(
        xlim=(-lim, lim),
        ylim=(-lim, lim),
        xlabel="n_x",
        ylabel="n_y",
        aspect="equal",
        title="Estimated normals (world, top view)",
    )
    a0.legend(loc="upper right", fontsize=8)
    fig.colorbar(sc, ax=a0, label="end-effector tilt (deg)")
    a1.bar(ang, err, width=0.8, color="tab:blue")
    a1.axhline(
        result["mean_error_deg"], color="tab:blue", ls="--", label=f"mean {result['mean_error_deg']:.2f} deg"
    )
    a1.axhline(PAPER_MEAN_ERROR_DEG["tactile"], color="tab:red", ls=":", label="paper, tactile: 1.51 deg")
    a1.set(
        xlabel="end-effector tilt (deg)",
        ylabel="angle error e_n (deg)",
        title=f"Tactile plane error ({result['source']})",
    )
    a1.legend(fontsize=8)
    return save_figure(fig, path, dpi=120)


def write_plane_results(result: dict[str, Any], out: Path) -> tuple[Path, Path]:
    return write_result(out / "plane.json", result), plot_plane_sweep(result, out / "plane.png")


def run_by_modality(
    trials: int = 12, max_tilt_deg: float = 45.0, seed: int = 0, progress=lambda x: x
) -> dict[str, Any]:
    """The stack's normal from each modality in the simulated cell, over random stand tilts."""
    from rotipbot.sim.episode import plane_by_modality_trial

    rng = np.random.default_rng(seed)
    tilts = rng.uniform(0.0, max_tilt_deg, trials)
    rows = [plane_by_modality_trial(float(t), seed + i) for i, t in progress(list(enumerate(tilts)))]
    summary = {}
    for m in PAPER_MEAN_ERROR_DEG:
        errs = [r[m] for r in rows if m in r]
        summary[m] = {
            "mean_error_deg": float(np.mean(errs)) if errs else None,
            "max_error_deg": float(np.max(errs)) if errs else None,
            "trials": len(errs),
            "paper_mean_deg": PAPER_MEAN_ERROR_DEG[m],
        }
    return {"modalities": summary, "trials": rows}
