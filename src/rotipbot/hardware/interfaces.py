"""Device interfaces shared by the simulated cell and real hardware.

The controller only sees these classes, so it cannot tell (and must not care) whether it
drives MuJoCo or a UR5e. Each device connects, reads and is sent commands; units are SI,
poses are 4x4 transforms in the robot's world (base) frame.
"""

from __future__ import annotations

import abc
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rotipbot.exceptions import InvalidInputError, RotipbotError


class DeviceNotConnectedError(RotipbotError):
    """A device was read or commanded before ``connect()`` or after ``disconnect()``."""


class ProtectiveStopError(RotipbotError):
    """The arm stopped itself: a force, speed or workspace limit was exceeded."""


class DeviceFaultError(RotipbotError):
    """A device failed in the middle of a task (a simulated cell whose physics went unstable,
    a driver that lost its link): what it reports can no longer be trusted, so the task ends."""


class Device(abc.ABC):
    """Lifecycle common to every device."""

    @abc.abstractmethod
    def connect(self) -> None: ...

    @abc.abstractmethod
    def disconnect(self) -> None: ...

    @property
    @abc.abstractmethod
    def is_connected(self) -> bool: ...

    def _require_connected(self) -> None:
        if not self.is_connected:
            raise DeviceNotConnectedError(f"{type(self).__name__} is not connected: call connect() first")

    def __enter__(self) -> Device:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()


class Wrapped:
    """A device around another one (a guard, a logger, a fault injector): its lifecycle is
    the inner device's. Mix it in before the interface it implements."""

    def __init__(self, inner: Device) -> None:
        self.inner = inner

    def connect(self) -> None:
        self.inner.connect()

    def disconnect(self) -> None:
        self.inner.disconnect()

    @property
    def is_connected(self) -> bool:
        return bool(self.inner.is_connected)


@dataclass(frozen=True)
class ArmState:
    pose: NDArray[np.float64]  # T_W^E
    twist: NDArray[np.float64]  # (v, w) in the world frame
    protective_stop: bool


class Clock(abc.ABC):
    """The time a controller runs on: wall time on a real cell, simulated time in MuJoCo
    (where sleeping is what advances the physics)."""

    @abc.abstractmethod
    def now(self) -> float:
        """Seconds since an arbitrary, fixed origin."""

    @abc.abstractmethod
    def sleep(self, seconds: float) -> None: ...


class WallClock(Clock):
    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        time.sleep(max(0.0, seconds))


class Arm(Device):
    """A Cartesian-controlled arm: the end-effector E follows a commanded pose."""

    @abc.abstractmethod
    def read(self) -> ArmState: ...

    def pose(self) -> NDArray[np.float64]:
        """T_W^E now."""
        return self.read().pose

    @property
    def protective_stopped(self) -> bool:
        return self.read().protective_stop

    @abc.abstractmethod
    def at_target(self, tol: float = 1e-5) -> bool:
        """Whether the last ``send_pose`` target has been reached (True after a twist command)."""

    @abc.abstractmethod
    def send_pose(self, T_W_E: NDArray[np.float64]) -> None:
        """Move towards a pose, within the arm's speed and acceleration limits."""

    @abc.abstractmethod
    def send_twist(self, twist: NDArray[np.float64]) -> None:
        """Move with a world-frame twist (v, w) until the next command."""


@dataclass(frozen=True)
class GripperState:
    width: float  # m between the fingers' tip axes
    force: float  # N of grip force (>= 0)


class Gripper(Device):
    @abc.abstractmethod
    def read(self) -> GripperState: ...

    @abc.abstractmethod
    def send(self, width: float, force_limit: float | None = None) -> None:
        """Position command with a grip-force limit (N)."""


@dataclass(frozen=True)
class TipMotorState:
    angle: float  # rad, unwrapped (many turns)
    velocity: float  # rad/s
    torque: float  # N m


class TipMotor(Device):
    """The motor that spins one RoTip about its axis."""

    @abc.abstractmethod
    def read(self) -> TipMotorState: ...

    @abc.abstractmethod
    def send_velocity(self, velocity: float) -> None: ...

    @abc.abstractmethod
    def hold(self) -> None:
        """Hold the current angle (the passive finger's mode)."""


@dataclass(frozen=True)
class RGBDFrame:
    rgb: NDArray[np.uint8]  # HxWx3, RGB order
    depth: NDArray[np.float32]  # HxW metres, 0 where no return
    K: NDArray[np.float64]  # 3x3 intrinsics


class RGBDCamera(Device):
    @abc.abstractmethod
    def read(self) -> RGBDFrame: ...


class WrenchSensor(Device):
    @abc.abstractmethod
    def read(self) -> NDArray[np.float64]:
        """(force, torque) acting on the tool, in the end-effector frame."""


@dataclass(frozen=True)
class TactileFrame:
    """What one RoTip gives: its camera's RGB image, when it was taken, and where the camera
    was (the tip's spin angle and ``T_E_C``, the camera in the end-effector frame, which
    follows the gripper width and the spin), and the sensor's no-contact frame, which every
    vision-based tactile pipeline compares against (captured when the device connected with
    the tip free; the same array in every frame). Nothing else: no depth, ids or force."""

    image: NDArray[np.uint8]  # HxWx3, RGB
    timestamp: float  # s, on the rig's clock
    spin: float  # rad, unwrapped
    T_E_C: NDArray[np.float64]
    reference: NDArray[np.uint8] | None = None  # HxWx3, RGB, no contact

    def __post_init__(self) -> None:
        im = self.image
        if (
            not isinstance(im, np.ndarray)
            or im.dtype != np.uint8
            or im.ndim != 3
            or im.shape[2] != 3
            or min(im.shape[:2]) < 16
        ):
            raise InvalidInputError(
                "tactile image must be a uint8 HxWx3 RGB array, at least 16 px a side, "
                f"got {getattr(im, 'dtype', type(im))} {getattr(im, 'shape', '')}"
            )
        if not np.isfinite(self.timestamp) or not np.isfinite(self.spin):
            raise InvalidInputError(
                f"tactile frame timestamp and spin must be finite, got {self.timestamp}, {self.spin}"
            )
        if np.shape(self.T_E_C) != (4, 4) or not np.all(np.isfinite(self.T_E_C)):
            raise InvalidInputError(f"T_E_C must be a finite 4x4 transform, got shape {np.shape(self.T_E_C)}")
        ref = self.reference
        if ref is not None and (
            not isinstance(ref, np.ndarray) or ref.dtype != np.uint8 or ref.shape != im.shape
        ):
            raise InvalidInputError(
                f"the reference frame must be a uint8 array shaped like the image {im.shape}, got "
                f"{getattr(ref, 'dtype', type(ref))} {getattr(ref, 'shape', '')}"
            )


class TactileSensor(Device):
    @abc.abstractmethod
    def read(self) -> TactileFrame | None:
        """The newest frame (the same one until the camera delivers the next), or None when
        none has arrived (a dropped stream)."""
