"""What perception costs per frame while feeding: the simulated sensor's rendering (zero on
a real RoTip, whose camera delivers the image) and each stage of the learned pipeline."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from rotipbot.perception.counting import along_feed, feed_counter
from rotipbot.perception.pipeline import LearnedPerception
from rotipbot.sim.cell import CellConfig
from rotipbot.sim.scenarios import PressRoll, SimRig, feed_velocity, press

FRAME_BUDGET_MS = 1000.0 / 30.0  # both tips' frames arrive every 33 ms


def perception_cost(
    frames: int = 60, material: str = "printer", seed: int = 0, edges: str | None = None
) -> dict[str, Any]:
    """Median milliseconds per pair of frames (both tips) of each stage, over ``frames``
    frames of a simulated feeding at 90 deg/s (``edges``: the sheet-end finder; None: the shipped one)."""
    rig = SimRig.create(CellConfig(material=material, n_sheets=8, seed=seed))
    perception = LearnedPerception(edges=edges)
    try:
        press(rig, PressRoll())
        rig.motors["passive"].hold()
        rig.motors["active"].send_velocity(feed_velocity(rig.cell, math.radians(90.0)))
        counter = feed_counter(step=math.radians(90.0) * rig.cell.sensor_model.membrane.radius / 30)
        stages: dict[str, list[float]] = {
            "render (simulation only)": [],
            "segment (both tips)": [],
            "sheet ends (active tip)": [],
            "count": [],
        }
        model = rig.cell.sensor_model
        for _ in range(frames):
            rig.clock.sleep(1 / 30)
            t0 = time.perf_counter()
            fa, fp = rig.tactile["active"].read(), rig.tactile["passive"].read()
            t1 = time.perf_counter()
            ma = perception.contact(fa)
            perception.contact(fp)
            t2 = time.perf_counter()
            edges = perception.edges(fa, ma)
            t3 = time.perf_counter()
            R_W_C = (rig.arm.pose() @ fa.T_E_C)[:3, :3]
            counter.update(along_feed(model, edges, R_W_C.T @ np.array([1.0, 0.0, 0.0])))
            t4 = time.perf_counter()
            for k, dt in zip(stages, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
                stages[k].append(dt * 1e3)
    finally:
        rig.close()
    med = {k: float(np.median(v)) for k, v in stages.items()}
    learned = med["segment (both tips)"] + med["sheet ends (active tip)"] + med["count"]
    return {
        "median_ms": med,
        "perception_ms": learned,
        "with_render_ms": learned + med["render (simulation only)"],
        "budget_ms": FRAME_BUDGET_MS,
        "frames": frames,
    }
