"""A RoTip's camera through OpenCV: a V4L2 device (opened by its stable ``/dev/v4l/by-id``
path) or, for tests and replays, a video file.

A grabber thread keeps only the newest frame, so ``read()`` never returns a frame that
waited in a driver queue; each frame is stamped with the rig's clock and with the tip's
spin and camera pose at the moment it arrived (``camera_pose``: the tip motor's angle and
the finger's mount, from the caller). At ``connect()`` the tip must be free: the median of
the first frames is the sensor's no-contact reference, which every frame then carries.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from rotipbot.exceptions import InvalidInputError, RotipbotError
from rotipbot.hardware.interfaces import Clock, TactileFrame, TactileSensor, WallClock

CameraPose = Callable[[], tuple[float, NDArray[np.float64]]]  # () -> (spin, T_E_C)


class CameraError(RotipbotError):
    """The camera could not be opened or stopped delivering frames."""


@dataclass(frozen=True)
class RoTipCameraConfig:
    source: str  # /dev/v4l/by-id/..., a device index such as "0", or a video file
    width: int = 640
    height: int = 480
    fps: float = 30.0
    reference_frames: int = 10  # frames of the free tip whose median is the reference
    open_timeout_s: float = 3.0

    def __post_init__(self) -> None:
        if not self.source:
            raise InvalidInputError("camera source must name a device path, an index or a video file")
        if not (16 <= self.width <= 4096 and 16 <= self.height <= 4096):
            raise InvalidInputError(f"camera size must be 16..4096 px a side, got {self.width}x{self.height}")
        if not (1.0 <= self.fps <= 240.0):
            raise InvalidInputError(f"camera fps must be 1..240, got {self.fps}")
        if not (1 <= self.reference_frames <= 100):
            raise InvalidInputError(f"reference_frames must be 1..100, got {self.reference_frames}")
        if not (0.1 <= self.open_timeout_s <= 60.0):
            raise InvalidInputError(f"open_timeout_s must be 0.1..60 s, got {self.open_timeout_s}")

    @property
    def is_file(self) -> bool:
        p = Path(self.source)
        return p.is_file() and not str(p).startswith("/dev/")


class RoTipCamera(TactileSensor):
    def __init__(
        self,
        config: RoTipCameraConfig,
        camera_pose: CameraPose,
        clock: Clock | None = None,
        capture: Callable[..., Any] = cv2.VideoCapture,
    ) -> None:
        self.config, self.camera_pose, self.clock = config, camera_pose, clock or WallClock()
        self._capture_factory = capture
        self._cap: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._latest: TactileFrame | None = None
        self.reference: NDArray[np.uint8] | None = None
        self.frames_received = 0

    @property
    def is_connected(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _open(self) -> Any:
        c = self.config
        if c.is_file:
            cap = self._capture_factory(c.source, cv2.CAP_FFMPEG)
        else:
            src: int | str = int(c.source) if c.source.isdigit() else c.source
            cap = self._capture_factory(src, cv2.CAP_V4L2)
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, c.width)
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, c.height)
            cap.set(cv2.CAP_PROP_FPS, c.fps)
            cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        if not cap.isOpened():
            raise CameraError(
                f"cannot open RoTip camera {c.source!r} (is it plugged in, and readable by this user? see docs/hardware.md)"
            )
        return cap

    def _grab(self) -> NDArray[np.uint8] | None:
        ok, bgr = self._cap.read()
        if not ok or bgr is None:
            return None
        if bgr.shape[:2] != (self.config.height, self.config.width) or bgr.ndim != 3:
            raise CameraError(
                f"camera {self.config.source!r} gives {bgr.shape[1]}x{bgr.shape[0]} frames, configured {self.config.width}x{self.config.height}"
            )
        return np.ascontiguousarray(bgr[:, :, ::-1])

    def connect(self) -> None:
        if self.is_connected:
            return
        self._cap = self._open()
        free: list[NDArray[np.uint8]] = []
        t_end = self.clock.now() + self.config.open_timeout_s
        while len(free) < self.config.reference_frames:
            img = self._grab()
            if img is not None:
                free.append(img)
            elif self.clock.now() > t_end:
                self._cap.release()
                raise CameraError(
                    f"camera {self.config.source!r} delivered {len(free)} of "
                    f"{self.config.reference_frames} reference frames in "
                    f"{self.config.open_timeout_s} s"
                )
        self.reference = np.median(np.stack(free), axis=0).astype(np.uint8)
        self._stop.clear()
        self._thread = threading.Thread(
            target=self._run, name=f"rotip-camera-{self.config.source}", daemon=True
        )
        self._thread.start()

    def _run(self) -> None:
        period = 1.0 / self.config.fps
        paced = self.config.is_file  # a file reads as fast as it decodes: play it at the camera's rate
        next_t = self.clock.now()
        while not self._stop.is_set():
            img = self._grab()
            if img is None:
                if paced:
                    break  # the recording ended: the newest frame goes stale, as a dead camera's would
                self._stop.wait(0.005)
                continue
            spin, T_E_C = self.camera_pose()
            frame = TactileFrame(
                image=img,
                timestamp=self.clock.now(),
                spin=float(spin),
                T_E_C=np.asarray(T_E_C, np.float64),
                reference=self.reference,
            )
            with self._lock:
                self._latest = frame
                self.frames_received += 1
            if paced:
                next_t += period
                self._stop.wait(max(0.0, next_t - self.clock.now()))

    def read(self) -> TactileFrame | None:
        if self._thread is None:
            self._require_connected()
        with self._lock:
            return self._latest

    def disconnect(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._thread = None
        if self._cap is not None:
            self._cap.release()
            self._cap = None
