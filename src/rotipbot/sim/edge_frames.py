"""Edge-detector training frames from simulated feeding (Sec. IV-C).

The analytic scenes of ``rotipbot.tactile.datasets`` press flat sheet steps into the tip;
in the simulator the fed sheets bend round the active tip and wrap it in wide, shaded
lobes that those scenes never show, so a detector trained on them alone misses edges in
the loop. These frames are the active tip's images during simulated episodes (rendered
by the simulated sensor itself, as the strategy sees them), labelled from the ground
truth behind each frame, and written into the same YOLO dataset.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from rotipbot._atomic import write_json
from rotipbot.control.episode import Strategy
from rotipbot.exceptions import InvalidInputError
from rotipbot.hardware.interfaces import TactileFrame
from rotipbot.perception.edges import check_detector_input
from rotipbot.sensor.calibration import load_calibration
from rotipbot.sim.cell import DEFAULT_TIMESTEP, CellConfig, check_timestep
from rotipbot.sim.devices import TactileTruth
from rotipbot.sim.episode import EpisodeConfig, run_sim_episode
from rotipbot.tactile.datasets import Progress, write_augmented, write_edge_manifest, write_window
from rotipbot.tactile.optics import load_optics
from rotipbot.tactile.randomise import Appearance, Randomisation, draw_optics, drift
from rotipbot.tactile.render import TactileRenderer, edge_map, sheet_boxes


@dataclass(frozen=True)
class SimEdgeSetConfig:
    materials: tuple[str, ...] = ("printer", "coated", "plastic")
    episodes: int = 4  # per material and speed
    speeds_deg_s: tuple[float, ...] = (90.0, 180.0)
    n_sheets: int = 6
    target: int = 4
    every: int = 3  # keep every k-th frame that touches: neighbours at 30 Hz are near copies
    centre_jitter_px: float = 40.0
    val_fraction: float = 0.25
    input_mode: str = "rgb"  # or "relative": windows of the change against the no-contact frame
    seed: int = 0
    timestep: float = DEFAULT_TIMESTEP  # the feedings' physics step (s)

    def __post_init__(self) -> None:
        check_detector_input(self.input_mode)
        check_timestep(self.timestep)
        if min(self.episodes, self.every) < 1 or not 1 <= self.target <= self.n_sheets:
            raise InvalidInputError(
                f"episodes and every must be >= 1 and 1 <= target <= n_sheets, got {self.episodes}, "
                f"{self.every}, {self.target}, {self.n_sheets}"
            )
        if not 0.0 <= self.val_fraction < 1.0:
            raise InvalidInputError(f"val_fraction must be in [0, 1), got {self.val_fraction}")


def map_episodes(
    fn: Callable[[Path, Any, int, Any], dict[str, Any]],
    out: Path,
    cfg: Any,
    jobs: list[Any],
    workers: int,
    progress: Progress,
) -> list[dict[str, Any]]:
    """``fn(out, cfg, j, job)`` for every job, in a process pool when ``workers`` > 1."""
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as pool:
            futures = [pool.submit(fn, out, cfg, j, job) for j, job in enumerate(jobs)]
            return [f.result() for f in progress(futures)]
    return [fn(out, cfg, j, job) for j, job in progress(list(enumerate(jobs)))]


def _edge_episode(out: Path, cfg: SimEdgeSetConfig, j: int, job: tuple[str, float, int]) -> dict[str, Any]:
    material, speed, q = job
    name = f"sim_{material}_{int(speed)}_{q:03d}"
    done = out / "episodes" / f"{name}.json"
    if done.is_file():  # resumed: this episode's windows are written
        return json.loads(done.read_text())
    split = "val" if q < int(round(cfg.episodes * cfg.val_fraction)) else "train"
    rng = np.random.default_rng([cfg.seed, j])
    touching = written = 0

    def record(frame: TactileFrame, truth: TactileTruth) -> None:  # runs inside this episode only
        nonlocal touching, written
        if not (truth.depth > 1e-5).any():
            return
        touching += 1
        if touching % cfg.every:
            return
        h, w = frame.image.shape[:2]
        mask = cv2.resize(
            (truth.depth > 1e-5).astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST
        ).astype(bool)
        boxes = sheet_boxes(cv2.resize(truth.object_id, (w, h), interpolation=cv2.INTER_NEAREST), mask)
        write_window(
            out,
            split,
            f"{name}_{touching:04d}",
            frame.image,
            boxes,
            mask,
            rng,
            cfg.centre_jitter_px,
            frame.reference if cfg.input_mode == "relative" else None,
        )
        written += 1

    # the oracle runs these episodes: the frames are the sensor's whatever perception counts
    ep_cfg = EpisodeConfig(
        material=material,
        n_sheets=cfg.n_sheets,
        target=cfg.target,
        strategy=Strategy(roll_speed_deg_s=speed),
        perception="oracle",
        seed=cfg.seed * 1000 + j,
        timestep=cfg.timestep,
    )
    res = run_sim_episode(ep_cfg, on_active_tactile=record)
    info = {
        "material": material,
        "speed_deg_s": speed,
        "seed": ep_cfg.seed,
        "split": split,
        "windows": written,
        "counted": res["counted"],
        "aborted": res["aborted"],
    }
    write_json(done, info)
    return info


def write_sim_edge_set(
    out: Path, cfg: SimEdgeSetConfig = SimEdgeSetConfig(), workers: int = 1, progress: Progress = lambda x: x
) -> dict[str, Any]:
    """Adds ``sim_*`` frames to the YOLO dataset in ``out`` (split by episode). Resumes:
    episodes already written are kept."""
    jobs = [(m, s, q) for m in cfg.materials for s in cfg.speeds_deg_s for q in range(cfg.episodes)]
    outcomes = map_episodes(_edge_episode, out, cfg, jobs, workers, progress)
    counts = {s: sum(e["windows"] for e in outcomes if e["split"] == s) for s in ("train", "val")}
    return write_edge_manifest(
        out,
        {"source": "sim", "counts": counts, "config": asdict(cfg), "episodes": outcomes},
        cfg.input_mode,
    )


@dataclass(frozen=True)
class FeedingSetConfig:
    """Frames of the active tip while simulated episodes feed sheets, for a segmenter that
    learns contact and sheet edges together. Each recorded frame is rendered ``looks``
    times: with the sensor's own optics, then with optics drawn around them
    (``randomisation``)."""

    materials: tuple[str, ...] = ("printer", "coated", "plastic", "cotton", "denim")
    speeds_deg_s: tuple[float, ...] = (90.0, 180.0)
    tilts_deg: tuple[float, ...] = (0.0, 60.0)
    episodes: int = 1  # per material, speed and tilt
    n_sheets: int = 6
    target: int = 4
    every: int = 2  # keep every k-th frame that touches
    max_frames: int = 90  # per episode and look, evenly spread: a stalled feeding must not fill the set
    looks: int = 2
    augmentations: int = 1
    val_every: int = 5  # every k-th episode is validation
    randomisation: Randomisation | None = Randomisation()
    seed: int = 0

    def __post_init__(self) -> None:
        if min(self.episodes, self.looks, self.every, self.max_frames) < 1 or self.val_every < 2:
            raise InvalidInputError("episodes, looks, every and max_frames must be >= 1, val_every >= 2")


def _feeding_episode(
    out: Path, cfg: FeedingSetConfig, j: int, job: tuple[str, float, float, int]
) -> dict[str, Any]:
    material, speed, tilt, q = job
    name = f"{material}_{int(speed)}_{int(tilt)}_{q:02d}"
    done = out / "episodes" / f"{name}.json"
    if done.is_file():  # resumed: this episode's frames are written
        return json.loads(done.read_text())
    split = "val" if j % cfg.val_every == cfg.val_every - 1 else "train"
    rng = np.random.default_rng([cfg.seed, j])
    recorded: list[tuple[NDArray[np.float32], NDArray[np.int16], tuple[NDArray[np.float32], ...]]] = []

    def record(frame: TactileFrame, truth: TactileTruth) -> None:
        if (truth.depth > 1e-5).any():
            recorded.append((truth.depth, truth.object_id, truth.exposure))

    ep_cfg = EpisodeConfig(
        material=material,
        n_sheets=cfg.n_sheets,
        target=cfg.target,
        stand_tilt_deg=tilt,
        strategy=Strategy(roll_speed_deg_s=speed),
        perception="oracle",  # the frames are the sensor's, whatever perception counts
        seed=cfg.seed * 1000 + j,
    )
    cell_cfg = CellConfig(material=material)
    model = load_calibration(cell_cfg.sensor)
    own = load_optics(model.name)
    res = run_sim_episode(ep_cfg, on_active_tactile=record)
    h, w = model.image_shape
    looks = [own] + [
        own if cfg.randomisation is None else draw_optics(own, rng, cfg.randomisation)
        for _ in range(cfg.looks - 1)
    ]
    kept = recorded[:: cfg.every]
    kept = [kept[i] for i in np.linspace(0, len(kept) - 1, min(len(kept), cfg.max_frames)).astype(int)]
    written = 0
    for li, optics in enumerate(looks):
        renderer = TactileRenderer(model, optics)
        reference = renderer.reference(rng)
        look = (
            None if li == 0 or cfg.randomisation is None else Appearance.draw((h, w), rng, cfg.randomisation)
        )
        for f, (depth, ids, exposure) in enumerate(kept):
            frame = renderer.render(depth, rng=rng, during=exposure)
            edges = edge_map(cv2.resize(ids, (w, h), interpolation=cv2.INTER_NEAREST), frame.mask)
            image, ref = frame.image, reference
            if look is not None:
                image, ref = look.apply(image), look.apply(drift(reference, rng, cfg.randomisation))
            written += write_augmented(
                out / split, f"{name}_{li}_{f:04d}", image, ref, frame.mask, cfg.augmentations, rng, edges
            )
    info = {
        "episode": name,
        "split": split,
        "samples": written,
        "seed": ep_cfg.seed,
        "counted": res["counted"],
        "aborted": res["aborted"],
    }
    write_json(done, info)
    return info


def write_feeding_set(
    out: Path, cfg: FeedingSetConfig = FeedingSetConfig(), workers: int = 1, progress: Progress = lambda x: x
) -> dict[str, Any]:
    """``{train,val}/{images,references,masks,edges}/``: the active tip's frames while feeding,
    the sensor's no-contact frame, the contact and each sheet's end (from the sheets'
    geometry behind every frame, :func:`~rotipbot.tactile.render.edge_map`), split by
    episode. Resumes: episodes already written are kept."""
    jobs = [
        (m, s, t, q)
        for m in cfg.materials
        for s in cfg.speeds_deg_s
        for t in cfg.tilts_deg
        for q in range(cfg.episodes)
    ]
    episodes = map_episodes(_feeding_episode, out, cfg, jobs, workers, progress)
    counts = {s: sum(e["samples"] for e in episodes if e["split"] == s) for s in ("train", "val")}
    manifest = {
        "kind": "segmentation",
        "source": "simulated feeding",
        "counts": counts,
        "config": asdict(cfg),
        "masks": "PNG, 255 = contact",
        "edges": "PNG, 255 = within 2 px of a sheet's end inside the contact",
        "episodes": episodes,
    }
    write_json(out / "manifest.json", manifest)
    return manifest
