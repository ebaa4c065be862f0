"""What perception costs per frame while feeding: the simulated sensor's rendering (zero on
a real RoTip, whose camera delivers the image) and each stage of the learned pipeline, both
in the simulator's loop (each pair of frames perceived right after it was rendered) and on
the same frames as a real sensor delivers them, a 30 Hz stream with the cores otherwise idle."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rotipbot.experiments.figures import pyplot, save_figure
from rotipbot.experiments.provenance import host, write_result
from rotipbot.hardware.interfaces import TactileFrame
from rotipbot.perception.counting import EdgeCounter, along_feed, feed_counter
from rotipbot.perception.pipeline import LearnedPerception, perceive_tips
from rotipbot.sim.cell import CellConfig
from rotipbot.sim.scenarios import PressRoll, SimRig, feed_velocity, press

FRAME_BUDGET_MS = 1000.0 / 30.0  # both tips' frames arrive every 33 ms
STAGES = ("segment (both tips)", "sheet ends (active tip)", "count")
SIDE_BY_SIDE = "as the episode runs it: both tips side by side, then count"
Pair = tuple[TactileFrame, TactileFrame, NDArray[np.float64]]  # active, passive, R_W_C of the active


def _stages(perception: LearnedPerception, counter: EdgeCounter, model: Any, pair: Pair) -> tuple[float, ...]:
    """Seconds of each stage for one pair of frames, one after the other."""
    fa, fp, R_W_C = pair
    t0 = time.perf_counter()
    ma = perception.contact(fa)
    perception.contact(fp)
    t1 = time.perf_counter()
    edges = perception.edges(fa, ma)
    t2 = time.perf_counter()
    counter.update(along_feed(model, edges, R_W_C.T @ np.array([1.0, 0.0, 0.0])))
    return t1 - t0, t2 - t1, time.perf_counter() - t2


def _episode_way(
    perception: LearnedPerception, counter: EdgeCounter, model: Any, pair: Pair
) -> tuple[float, ...]:
    """Seconds for one pair of frames as ``Episode.feed`` perceives it (``perceive_tips``)."""
    fa, fp, R_W_C = pair
    t0 = time.perf_counter()
    _, edges = perceive_tips(perception, {"active": fa, "passive": fp}, "active")
    assert edges is not None
    counter.update(along_feed(model, edges, R_W_C.T @ np.array([1.0, 0.0, 0.0])))
    return (time.perf_counter() - t0,)


def _stream(perceive: Callable[[Pair], tuple[float, ...]], pairs: list[Pair]) -> list[tuple[float, ...]]:
    """Each pair perceived when its 30 Hz slot comes, as a sensor's frames arrive."""
    times, t0 = [], time.perf_counter()
    for k, pair in enumerate(pairs):
        time.sleep(max(0.0, t0 + k / 30 - time.perf_counter()))
        times.append(perceive(pair))
    return times


def _medians(times: list[tuple[float, ...]], names: tuple[str, ...]) -> dict[str, float]:
    return {k: float(np.median([t[i] for t in times]) * 1e3) for i, k in enumerate(names)}


def perception_cost(
    frames: int = 60,
    material: str = "printer",
    seed: int = 0,
    edges: str | None = None,
    segmenter: str | None = None,
) -> dict[str, Any]:
    """Median milliseconds per pair of frames (both tips) over ``frames`` frames of a
    simulated feeding at 90 deg/s (``edges``, ``segmenter``: the sheet-end finder and the
    contact segmenter; None: the shipped ones):
    each stage one after the other (``median_ms`` in the simulator's loop, ``stream_ms`` on
    the same frames replayed at 30 Hz), and the whole pair as the episode perceives it, the
    passive tip segmented beside the active tip's segmentation and sheet ends
    (``perception_ms``, ``stream_perception_ms``)."""
    machine = host()  # before the timing, on the idle cores
    rig = SimRig.create(CellConfig(material=material, n_sheets=8, seed=seed))
    perception = LearnedPerception(segmenter=segmenter, edges=edges)
    model = rig.cell.sensor_model
    step = math.radians(90.0) * model.membrane.radius / 30
    pairs: list[Pair] = []
    in_loop: list[tuple[float, ...]] = []
    try:
        press(rig, PressRoll())
        rig.motors["passive"].hold()
        rig.motors["active"].send_velocity(feed_velocity(rig.cell, math.radians(90.0)))
        staged, whole = feed_counter(step=step), feed_counter(step=step)
        for k in range(frames):
            rig.clock.sleep(1 / 30)
            t0 = time.perf_counter()
            fa, fp = rig.tactile["active"].read(), rig.tactile["passive"].read()
            render = time.perf_counter() - t0
            pairs.append((fa, fp, (rig.arm.pose() @ fa.T_E_C)[:3, :3]))
            # each way runs first, right after the render, on every other frame
            if k % 2:
                whole_s = _episode_way(perception, whole, model, pairs[-1])
                stages_s = _stages(perception, staged, model, pairs[-1])
            else:
                stages_s = _stages(perception, staged, model, pairs[-1])
                whole_s = _episode_way(perception, whole, model, pairs[-1])
            in_loop.append((render, *stages_s, *whole_s))
    finally:
        rig.close()
    med = _medians(in_loop, ("render (simulation only)", *STAGES, SIDE_BY_SIDE))
    perception_ms = med.pop(SIDE_BY_SIDE)
    staged, whole = feed_counter(step=step), feed_counter(step=step)
    stream = _medians(_stream(lambda p: _stages(perception, staged, model, p), pairs), STAGES)
    stream_whole = _medians(
        _stream(lambda p: _episode_way(perception, whole, model, p), pairs), (SIDE_BY_SIDE,)
    )
    return {
        "median_ms": med,
        "sequential_ms": sum(med[k] for k in STAGES),
        "perception_ms": perception_ms,
        "with_render_ms": perception_ms + med["render (simulation only)"],
        "stream_ms": stream,
        "stream_sequential_ms": sum(stream.values()),
        "stream_perception_ms": stream_whole[SIDE_BY_SIDE],
        "budget_ms": FRAME_BUDGET_MS,
        "frames": frames,
        "edges": edges,
        "segmenter": segmenter,
        "host": machine,
    }


def plot_perception_cost(cost: dict[str, Any], path: Path) -> Path:
    """Each stage stacked per pair of frames, in the loop and on the stream, and the pair as
    the episode perceives it (both tips side by side), against 30 Hz."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.6))
    rows = {
        "in the loop, one after the other": cost["median_ms"],
        "30 Hz stream, one after the other": {"render (simulation only)": 0.0, **cost["stream_ms"]},
    }
    left = np.zeros(len(rows))
    for stage in cost["median_ms"]:
        ms = np.array([r[stage] for r in rows.values()])
        ax.barh(list(rows), ms, left=left, label=stage)
        left += ms
    sides = {
        "in the loop, side by side": (cost["median_ms"]["render (simulation only)"], cost["perception_ms"]),
        "30 Hz stream, side by side": (0.0, cost["stream_perception_ms"]),
    }
    ax.barh(list(sides), [r for r, _ in sides.values()], color="C0")
    ax.barh(
        list(sides),
        [p for _, p in sides.values()],
        left=[r for r, _ in sides.values()],
        color="0.45",
        label="segment + sheet ends + count, side by side",
    )
    ax.axvline(cost["budget_ms"], color="k", ls=":", lw=1, label="30 Hz")
    ax.set(xlabel="ms per pair of frames (both tips)", title="Learned perception per frame pair (2 cores)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return save_figure(fig, path, dpi=110)


def write_perception_cost(cost: dict[str, Any], out: Path) -> tuple[Path, Path]:
    json_path = write_result(out / "perception-cost.json", cost)
    return json_path, plot_perception_cost(cost, out / "perception-cost.png")
