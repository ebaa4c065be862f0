"""`rotipbot demo`: one full simulated episode with a video, a strip of tactile frames and a report."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from rotipbot._atomic import write_atomic, write_json
from rotipbot.experiments.provenance import environment
from rotipbot.sim.devices import render_view
from rotipbot.sim.episode import EpisodeConfig, run_sim_episode
from rotipbot.sim.record import write_video

VIDEO_FPS = 10  # frames grabbed per simulated second


def tactile_strip(images: list[np.ndarray], n: int = 8) -> np.ndarray:
    """Active-tip frames, as the strategy saw them, evenly spaced over the feeding."""
    picks = np.linspace(0, len(images) - 1, min(n, len(images))).astype(int)
    return np.hstack([images[i] for i in picks])


def run_demo(
    out: Path,
    cfg: EpisodeConfig | None = None,
    on_event: Callable[[dict[str, Any]], None] | None = None,
    log: bool = False,
) -> dict[str, Any]:
    cfg = cfg or EpisodeConfig()
    out.mkdir(parents=True, exist_ok=True)
    frames: list[np.ndarray] = []
    state: dict[str, Any] = {"renderer": None, "next": 0.0}

    def grab(cell) -> None:
        if cell.time + 1e-9 < state["next"]:
            return
        state["next"] += 1.0 / VIDEO_FPS
        if state["renderer"] is None:
            import mujoco  # after rotipbot.sim, which picks the offscreen GL back-end

            state["renderer"] = mujoco.Renderer(cell.model, 360, 480)
        frames.append(render_view(state["renderer"], cell, "side"))

    res = run_sim_episode(
        cfg, on_event=on_event, keep=True, on_step=grab, log_path=out / "episode.mcap" if log else None
    )
    rig, ep_log = res.pop("_rig"), res.pop("_log")
    if state["renderer"] is not None:
        state["renderer"].close()
    rig.close()
    files = {}
    if frames:
        files["video"] = str(write_atomic(out / "episode.gif", lambda p: write_video(frames, p, ".gif")))
    if ep_log.tactile_frames:
        import cv2

        strip = tactile_strip(ep_log.tactile_frames)
        png = cv2.imencode(".png", strip[:, :, ::-1])[1].tobytes()
        files["tactile_strip"] = str(
            write_atomic(out / "tactile_strip.png", lambda p: Path(p).write_bytes(png))
        )
    if log:
        files["log"] = str(out / "episode.mcap")
    files["rig_calibration"] = str(rig.calibration.save(out / "rig.json"))
    res["files"] = files
    res["environment"] = environment()
    write_json(out / "episode.json", res)
    lines = [
        "# RoTipBot demo episode (simulation)",
        "",
        f"- {cfg.n_sheets} {cfg.material} sheets, stand tilt {cfg.stand_tilt_deg} deg, target {cfg.target}, seed {cfg.seed}",
        f"- tactile perception: {cfg.perception}"
        + (" (the simulator's ground truth: the upper bound)" if cfg.perception == "oracle" else ""),
        f"- press: {res['press']['wrist_estimate_N']:.2f} N at the wrist, {sum(res['press']['true_tip_forces_N']):.2f} N true on the tips"
        if res.get("press")
        else "- press: not reached",
        f"- outcome: {'aborted in ' + res['aborted']['phase'] + ': ' + res['aborted']['reason'] if res['aborted'] else 'completed'}",
        f"- counted {res['counted']}, grasped {res['grasped']} (ground truth): SR {res['success_rate']:.2f}",
        f"- robot time {res['robot_time_s']:.1f} s -> {res['ppm']:.1f} pages per minute; wall time {res['wall_s']:.1f} s",
        f"- count times (s into feeding): {', '.join(f'{t:.2f}' for t in res['count_at_s'])}",
        "",
        f"- produced with rotipbot {res['environment']['versions']['rotipbot']} (commit "
        f"{res['environment']['commit']}), MuJoCo {res['environment']['versions']['mujoco']}, "
        f"onnxruntime {res['environment']['versions']['onnxruntime']}, on "
        f"{res['environment']['machine']}, {res['environment']['time']}",
        "",
        "| t (s) | phase | event |",
        "|---|---|---|",
        *[f"| {e['t']:.2f} | {e['phase']} | {e['what']} |" for e in res["events"]],
    ]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    return res
