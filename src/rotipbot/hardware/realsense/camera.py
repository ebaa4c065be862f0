"""The wrist RGB-D camera (Intel RealSense D435) through ``pyrealsense2``.

Colour 640x480 rgb8 and depth z16, both at 30 Hz; depth is aligned to the colour image,
so that a marker's pixels index its depth, and scaled to metres with the device's own
depth unit. The intrinsics are the colour stream's (after alignment both images share
them). A recording (``.db3`` from ``pyrealsense2``'s recorder, or a ``.bag`` from the
RealSense viewer) replays through the same driver: ``RealSenseConfig(playback=...)``.

``pyrealsense2`` needs Debian's ``libusb-1.0-0``; it is imported when a camera connects,
so the rest of the package runs without it.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rotipbot.exceptions import InvalidInputError, RotipbotError
from rotipbot.geometry.checks import finite_array
from rotipbot.hardware.interfaces import RGBDCamera, RGBDFrame


class RealSenseError(RotipbotError):
    """The RealSense camera (or its recording) could not be opened or stopped delivering."""


def _rs() -> Any:
    try:
        import pyrealsense2 as rs
    except ImportError as exc:
        raise RealSenseError(
            "the RealSense driver needs pyrealsense2 and Debian's libusb-1.0-0: "
            "pip install 'rotipbot[hardware]' and apt-get install libusb-1.0-0 "
            f"({exc})"
        ) from exc
    return rs


@dataclass(frozen=True)
class RealSenseConfig:
    serial: str | None = None  # None: the only camera connected
    playback: str | None = None  # a recording to replay instead of a live camera
    width: int = 640
    height: int = 480
    fps: int = 30
    timeout_ms: int = 1000  # a frame must arrive within this long
    real_time: bool = True  # playback: at the recorded rate (False: as fast as read)

    def __post_init__(self) -> None:
        if (self.width, self.height) not in ((640, 480), (848, 480), (1280, 720)):
            raise InvalidInputError(
                f"the D435 streams 640x480, 848x480 or 1280x720 colour; got {self.width}x{self.height}"
            )
        if self.fps not in (6, 15, 30, 60):
            raise InvalidInputError(f"the D435 streams at 6, 15, 30 or 60 Hz; got {self.fps}")
        if not 50 <= self.timeout_ms <= 10000:
            raise InvalidInputError(f"timeout_ms must be 50..10000, got {self.timeout_ms}")
        if self.playback is not None and not Path(self.playback).is_file():
            raise InvalidInputError(f"no RealSense recording at {self.playback}")


class RealSenseCamera(RGBDCamera):
    def __init__(self, config: RealSenseConfig = RealSenseConfig()) -> None:
        self.config = config
        self._pipeline: Any = None
        self._align: Any = None
        self._scale = 0.0
        self._K = np.eye(3)

    @property
    def source(self) -> str:
        c = self.config
        return f"recording {c.playback}" if c.playback else f"RealSense {c.serial or '(first found)'}"

    @property
    def is_connected(self) -> bool:
        return self._pipeline is not None

    def connect(self) -> None:
        if self.is_connected:
            return
        rs, c = _rs(), self.config
        cfg = rs.config()
        if c.playback:
            cfg.enable_device_from_file(str(c.playback), repeat_playback=False)
        else:
            if c.serial:
                cfg.enable_device(c.serial)
            cfg.enable_stream(rs.stream.color, c.width, c.height, rs.format.rgb8, c.fps)
            cfg.enable_stream(rs.stream.depth, c.width, c.height, rs.format.z16, c.fps)
        pipeline = rs.pipeline()
        try:
            profile = pipeline.start(cfg)
        except RuntimeError as exc:
            raise RealSenseError(f"cannot start {self.source}: {exc}") from exc
        try:
            device = profile.get_device()
            if c.playback:
                device.as_playback().set_real_time(c.real_time)
            self._scale = float(device.first_depth_sensor().get_depth_scale())
            colour = profile.get_stream(rs.stream.color).as_video_stream_profile()
            i = colour.get_intrinsics()
        except RuntimeError as exc:
            pipeline.stop()
            raise RealSenseError(f"{self.source} has no colour and depth streams: {exc}") from exc
        if not 1e-5 <= self._scale <= 1e-2:
            pipeline.stop()
            raise RealSenseError(f"{self.source}: implausible depth unit {self._scale} m")
        self._K = np.array([[i.fx, 0.0, i.ppx], [0.0, i.fy, i.ppy], [0.0, 0.0, 1.0]])
        self._align = rs.align(rs.stream.color)
        self._pipeline = pipeline

    def disconnect(self) -> None:
        if self._pipeline is not None:
            try:
                self._pipeline.stop()
            finally:
                self._pipeline = None

    def read(self) -> RGBDFrame:
        """The newest colour frame and the depth aligned to it (metres, 0 where no return)."""
        self._require_connected()
        try:
            frames = self._align.process(self._pipeline.wait_for_frames(self.config.timeout_ms))
        except RuntimeError as exc:
            raise RealSenseError(
                f"{self.source}: no frame within {self.config.timeout_ms} ms ({exc})"
            ) from exc
        colour, depth = frames.get_color_frame(), frames.get_depth_frame()
        if not colour or not depth:
            raise RealSenseError(f"{self.source}: a frame set without colour or depth")
        rgb = np.array(colour.get_data(), np.uint8, copy=True)
        d = np.asarray(depth.get_data(), np.uint16).astype(np.float32) * self._scale
        if rgb.ndim != 3 or rgb.shape[:2] != d.shape:
            raise RealSenseError(f"{self.source}: colour {rgb.shape} and depth {d.shape} do not match")
        return RGBDFrame(rgb=rgb, depth=d, K=self._K.copy())


def write_recording(
    path: str | os.PathLike[str],
    frames: Iterable[tuple[NDArray[np.uint8], NDArray[np.floating]]],
    K: NDArray[np.float64],
    fps: int = 30,
    depth_unit: float = 0.001,
) -> Path:
    """Record RGB-D frames (RGB uint8, depth in metres) as a RealSense recording that
    :class:`RealSenseCamera` replays: a stand-in D435 for tests, or simulated frames
    played through the real driver. ``path`` must end in ``.db3`` (librealsense's format)."""
    rs, p = _rs(), Path(path)
    if p.suffix != ".db3":
        raise InvalidInputError(f"a RealSense recording is a .db3 file, got {p.name}")
    K = finite_array(K, "K", (3, 3))
    items = list(frames)
    if not items:
        raise InvalidInputError("no frames to record")
    h, w = items[0][0].shape[:2]
    intr = rs.intrinsics()
    intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy = w, h, K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    intr.model, intr.coeffs = rs.distortion.none, [0.0] * 5
    device = rs.software_device()
    sensors, profiles = [], []
    for uid, (name, kind, fmt, bpp) in enumerate(
        (("Depth", rs.stream.depth, rs.format.z16, 2), ("Color", rs.stream.color, rs.format.rgb8, 3))
    ):
        s = device.add_sensor(name)
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps = kind, 0, uid, w, h, fps
        vs.bpp, vs.fmt, vs.intrinsics = bpp, fmt, intr
        profiles.append(s.add_video_stream(vs))
        sensors.append(s)
    sensors[0].add_read_only_option(rs.option.depth_units, depth_unit)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.unlink(missing_ok=True)
    recorder = rs.recorder(str(p), device)
    queue = rs.frame_queue(len(items) * 2 + 2)
    for s, prof in zip(sensors, profiles):
        s.open(prof)
        s.start(queue)
    for n, (rgb, depth) in enumerate(items):
        if rgb.shape != (h, w, 3) or rgb.dtype != np.uint8 or np.shape(depth) != (h, w):
            raise InvalidInputError(f"frame {n}: RGB must be {h}x{w}x3 uint8 and depth {h}x{w}")
        z = np.clip(np.rint(np.nan_to_num(np.asarray(depth, np.float64)) / depth_unit), 0, 65535).astype(
            np.uint16
        )
        for s, prof, pixels, bpp in ((sensors[0], profiles[0], z, 2), (sensors[1], profiles[1], rgb, 3)):
            f = rs.software_video_frame()
            f.pixels, f.bpp, f.stride = np.ascontiguousarray(pixels), bpp, w * bpp
            f.timestamp, f.domain, f.frame_number = n * 1000.0 / fps, rs.timestamp_domain.hardware_clock, n
            f.profile = prof.as_video_stream_profile()
            s.on_video_frame(f)
    for s in sensors:
        s.stop()
        s.close()
    del recorder  # the recording is complete once the recorder is released
    return p
