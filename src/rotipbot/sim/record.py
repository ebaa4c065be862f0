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


def record_press_and_roll(cfg: CellConfig, out: Path, roll_time: float = 4.0, camera: str = "side", size: tuple[int, int] = (480, 640)) -> dict:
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


def write_video(frames: list[np.ndarray], path: Path, kind: str) -> None:
    if kind == ".gif":
        from PIL import Image

        imgs = [Image.fromarray(f) for f in frames[::2]]
        imgs[0].save(path, format="GIF", save_all=True, append_images=imgs[1:], duration=int(2000 / FPS), loop=0)
        return
    import cv2

    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (w, h))
    if not writer.isOpened():
        raise InvalidInputError("OpenCV could not open an MP4 writer on this machine; record a .gif instead")
    for f in frames:
        writer.write(f[:, :, ::-1])
    writer.release()
