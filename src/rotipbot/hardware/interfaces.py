"""Device interfaces shared by the simulated cell and real hardware.

The controller only sees these classes, so it cannot tell (and must not care) whether it
drives MuJoCo or a UR5e. Each device connects, reads and is sent commands; units are SI,
poses are 4x4 transforms in the robot's world (base) frame.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rotipbot.exceptions import RotipbotError


class DeviceNotConnectedError(RotipbotError):
    """A device was read or commanded before ``connect()`` or after ``disconnect()``."""


class ProtectiveStopError(RotipbotError):
    """The arm stopped itself: a force, speed or workspace limit was exceeded."""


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


@dataclass(frozen=True)
class ArmState:
    pose: NDArray[np.float64]  # T_W^E
    twist: NDArray[np.float64]  # (v, w) in the world frame
    protective_stop: bool


class Arm(Device):
    """A Cartesian-controlled arm: the end-effector E follows a commanded pose."""

    @abc.abstractmethod
    def read(self) -> ArmState: ...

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
class TactileReading:
    """What one RoTip senses. ``depth`` is the membrane indentation (m) per image pixel
    (on a grid of ``stride`` pixels), ``object_id`` which object indents it (-1: none)."""

    depth: NDArray[np.float32]
    object_id: NDArray[np.int16]
    stride: int
    force: NDArray[np.float64]  # total contact force on the tip, end-effector frame
    spin: float  # tip angle (rad) when read
    T_E_C: NDArray[np.float64]  # the sensor camera in the end-effector frame when read (mount, gripper width, spin)


class TactileSensor(Device):
    @abc.abstractmethod
    def read(self) -> TactileReading: ...
