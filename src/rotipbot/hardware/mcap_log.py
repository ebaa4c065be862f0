"""Log an episode's streams and commands to MCAP, which Foxglove opens as it is.

Messages are JSON with Foxglove's schemas where one fits (``foxglove.PoseInFrame``,
``foxglove.RawImage``, ``foxglove.CompressedImage``, ``foxglove.Log``) and plain JSON
otherwise. Needs the optional extra ``rotipbot[log]`` (the ``mcap`` package).
"""

from __future__ import annotations

import base64
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from rotipbot.exceptions import RotipbotError
from rotipbot.hardware.interfaces import Clock
from rotipbot.hardware.rig import Rig

SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.PoseInFrame": {
        "type": "object",
        "properties": {
            "timestamp": {"type": "object"},
            "frame_id": {"type": "string"},
            "pose": {"type": "object"},
        },
    },
    "foxglove.RawImage": {
        "type": "object",
        "properties": {
            "timestamp": {"type": "object"},
            "frame_id": {"type": "string"},
            "width": {"type": "integer"},
            "height": {"type": "integer"},
            "encoding": {"type": "string"},
            "step": {"type": "integer"},
            "data": {"type": "string", "contentEncoding": "base64"},
        },
    },
    "foxglove.CompressedImage": {
        "type": "object",
        "properties": {
            "timestamp": {"type": "object"},
            "frame_id": {"type": "string"},
            "format": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"},
        },
    },
    "foxglove.Log": {
        "type": "object",
        "properties": {
            "timestamp": {"type": "object"},
            "level": {"type": "integer"},
            "message": {"type": "string"},
            "name": {"type": "string"},
        },
    },
    "rotipbot.Json": {"type": "object"},
}


def _stamp(t: float) -> dict[str, int]:
    sec = int(t)
    return {"sec": sec, "nsec": int(round((t - sec) * 1e9))}


class McapLog:
    """Channels are created on first use; ``close()`` finishes the file."""

    def __init__(self, path: Path) -> None:
        try:
            from mcap.writer import Writer
        except ImportError as exc:
            raise RotipbotError(
                "MCAP logging needs the extra: pip install -e '.[log]' (the mcap package)"
            ) from exc
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._f = open(path, "wb")
        self._w: Any = Writer(self._f)  # mcap ships no annotations for it
        self._w.start(profile="", library="rotipbot")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}

    def _channel(self, topic: str, schema: str) -> int:
        if topic not in self._channels:
            if schema not in self._schemas:
                self._schemas[schema] = self._w.register_schema(
                    name=schema, encoding="jsonschema", data=json.dumps(SCHEMAS[schema]).encode()
                )
            self._channels[topic] = self._w.register_channel(
                topic=topic, message_encoding="json", schema_id=self._schemas[schema]
            )
        return self._channels[topic]

    def write(self, topic: str, t: float, msg: dict[str, Any], schema: str = "rotipbot.Json") -> None:
        ns = int(round(t * 1e9))
        self._w.add_message(
            self._channel(topic, schema), log_time=ns, publish_time=ns, data=json.dumps(msg).encode()
        )

    def pose(self, topic: str, t: float, T: NDArray[np.float64], frame: str = "world") -> None:
        q = Rotation.from_matrix(T[:3, :3]).as_quat()  # x, y, z, w
        self.write(
            topic,
            t,
            {
                "timestamp": _stamp(t),
                "frame_id": frame,
                "pose": {
                    "position": dict(zip("xyz", map(float, T[:3, 3]))),
                    "orientation": dict(zip("xyzw", map(float, q))),
                },
            },
            "foxglove.PoseInFrame",
        )

    def depth_image(self, topic: str, t: float, depth_m: NDArray[np.floating[Any]]) -> None:
        img = np.clip(depth_m * 1e6, 0, 65535).astype("<u2")  # micrometres
        self.write(
            topic,
            t,
            {
                "timestamp": _stamp(t),
                "frame_id": topic,
                "width": int(img.shape[1]),
                "height": int(img.shape[0]),
                "encoding": "16UC1",
                "step": int(img.shape[1] * 2),
                "data": base64.b64encode(img.tobytes()).decode(),
            },
            "foxglove.RawImage",
        )

    def png(self, topic: str, t: float, rgb: NDArray[np.uint8]) -> None:
        import cv2

        data = cv2.imencode(".png", rgb[:, :, ::-1])[1].tobytes()
        self.write(
            topic,
            t,
            {
                "timestamp": _stamp(t),
                "frame_id": topic,
                "format": "png",
                "data": base64.b64encode(data).decode(),
            },
            "foxglove.CompressedImage",
        )

    def event(self, t: float, e: dict[str, Any]) -> None:
        self.write(
            "/events",
            t,
            {"timestamp": _stamp(t), "level": 2, "name": e["phase"], "message": json.dumps(e)},
            "foxglove.Log",
        )

    def close(self) -> None:
        self._w.finish()
        self._f.close()


class RigLogger:
    """Logs a rig's streams at ``rate_hz`` whenever it is called with the rig's clock time:
    arm pose (and its commanded target where the arm exposes one), wrist wrench, gripper, tip
    angles and speeds, both tips' tactile images. The simulator calls it every physics step;
    a real cell's control loop calls it every cycle."""

    def __init__(self, log: McapLog, rig: Rig, rate_hz: float = 30.0) -> None:
        self.log, self.rig, self.period = log, rig, 1.0 / rate_hz
        self._next = 0.0

    def __call__(self, t: float) -> None:
        if t + 1e-9 < self._next:
            return
        # keep the rate's phase; a clock far ahead (wall time, a pause) starts it afresh
        self._next = self._next + self.period if t - self._next < self.period else t + self.period
        rig, log = self.rig, self.log
        log.pose("/arm/pose", t, rig.arm.pose())
        target = getattr(rig.arm, "target", None)  # the simulated arm's commanded pose
        if target is not None:
            log.pose("/arm/command", t, target)
        log.write("/wrench", t, {"force_torque": [float(x) for x in rig.wrench.read()]})
        g = rig.gripper.read()
        log.write("/gripper", t, {"width": g.width, "force": g.force})
        for name in ("active", "passive"):
            m = rig.motors[name].read()
            log.write(
                f"/tip/{name}/motor",
                t,
                {k: float(v) for k, v in vars(m).items() if isinstance(v, (int, float))},
            )
            f = rig.tactile[name].read()
            if f is not None:
                log.png(f"/tactile/{name}/image", f.timestamp, f.image)


class LoggingClock(Clock):
    """A clock that calls ``tick(now)`` after every sleep: how a real cell's episode, which
    sleeps in every control cycle, feeds a :class:`RigLogger` as the simulator's steps do."""

    def __init__(self, clock: Clock, tick: Callable[[float], None]) -> None:
        self.clock, self.tick = clock, tick

    def now(self) -> float:
        return self.clock.now()

    def sleep(self, seconds: float) -> None:
        self.clock.sleep(seconds)
        self.tick(self.clock.now())
