"""Record a scripted press-and-roll to MP4 or GIF, for people who would rather look than read."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from rotipbot._atomic import write_atomic
from rotipbot.exceptions import InvalidInputError
from rotipbot.sim.cell import CellConfig
from rotipbot.sim.scenarios import PressRoll, SimRig, press, roll

FPS = 30


def record_press_and_roll(
    cfg: CellConfig,
    out: Path,
    roll_time: float = 4.0,
    camera: str = "side",
    size: tuple[int, int] = (480, 640),
) -> dict:
    """Press both tips onto the stack, spin the active one, and save what the camera saw."""
    if out.suffix.lower() not in (".mp4", ".gif"):
        raise InvalidInputError(f"output must end in .mp4 or .gif, got '{out.name}'")
    rig = SimRig.create(cfg)
    renderer = mujoco.Renderer(rig.cell.model, *size)
    frames: list[np.ndarray] = []

    def grab(r: SimRig) -> None:
        if round(r.cell.time * 100) % round(100 / FPS) == 0:
            renderer.update_scene(r.cell.data, camera=camera)
            frames.append(renderer.render().copy())

    try:
        press(rig)
        grab(rig)
        roll(rig, PressRoll(roll_time=roll_time), on_step=grab)
    finally:
        renderer.close()
        fed, edges = rig.cell.sheets_between_fingers(), [rig.cell.edge_x(i) for i in range(cfg.n_sheets)]
        rig.close()
    write_atomic(out, lambda p: write_video(frames, p, out.suffix.lower()))
    return {"frames": len(frames), "sheets_fed": fed, "top_edge_travel_mm": edges[-1] * 1e3}


def tactile_before_after(cfg: CellConfig, out: Path, frames: int = 6, roll_time: float = 3.0) -> dict:
    """The active tip's image while feeding, at the same moments, from two indentation
    models: the rigid 6 mm segments on a 4-px grid (top row) and the smooth sheet surface
    on a 2-px grid that the simulated sensor renders (bottom row)."""
    import cv2

    from rotipbot.sim.devices import SimTactileSensor

    rig = SimRig.create(cfg)
    coarse = SimTactileSensor(rig.cell, "active", stride=4, seed=cfg.seed, smoothing_passes=0)
    coarse.connect()
    shots: list[tuple[np.ndarray, np.ndarray]] = []
    every = max(1, int(round(roll_time * 100 / frames)))
    step = {"k": 0}

    def grab(r: SimRig) -> None:
        step["k"] += 1
        if step["k"] % every == 0 and len(shots) < frames:
            shots.append((coarse.read().image, r.tactile["active"].read().image))

    try:
        press(rig)
        roll(rig, PressRoll(roll_time=roll_time), on_step=grab)
    finally:
        rig.close()
    rows = [np.hstack([s[k][::2, ::2] for s in shots]) for k in (0, 1)]
    png = cv2.imencode(".png", np.vstack(rows)[:, :, ::-1])[1].tobytes()
    write_atomic(out, lambda p: Path(p).write_bytes(png))
    return {"frames": len(shots)}


def write_video(frames: list[np.ndarray], path: Path, kind: str) -> None:
    if kind == ".gif":
        from PIL import Image

        imgs = [Image.fromarray(f) for f in frames[::2]]
        imgs[0].save(
            path, format="GIF", save_all=True, append_images=imgs[1:], duration=int(2000 / FPS), loop=0
        )
        return
    import cv2

    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (w, h))
    if not writer.isOpened():
        raise InvalidInputError("OpenCV could not open an MP4 writer on this machine; record a .gif instead")
    for f in frames:
        writer.write(f[:, :, ::-1])
    writer.release()
