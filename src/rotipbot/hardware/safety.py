"""The safety supervisor between the strategy and a cell's devices.

:func:`supervise` wraps every device of a :class:`~rotipbot.hardware.rig.Rig` in a guard
with the same interface, so the strategy cannot tell it is there: each command is checked
against :class:`SafetyLimits` *before* it reaches the driver (a command over a limit is
refused, never clamped, since a strategy that asks for it is wrong), every read is a
watchdog on its stream (a read that fails or arrives late stops the cell, naming the
device), and a protective or emergency stop reported by the arm ends the episode.
:func:`safe_stop` puts the cell into its safe state: arm stopped, both tips holding, the
gripper left as it is (it may be holding sheets).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from rotipbot.exceptions import InvalidInputError, RotipbotError
from rotipbot.hardware.interfaces import (
    Arm,
    ArmState,
    Device,
    Gripper,
    GripperState,
    ProtectiveStopError,
    RGBDCamera,
    RGBDFrame,
    TactileFrame,
    TactileSensor,
    TipMotor,
    TipMotorState,
    Wrapped,
    WrenchSensor,
)
from rotipbot.hardware.rig import Rig


class SafetyStopError(ProtectiveStopError):
    """The supervisor stopped the cell: a stream went silent or a limit was exceeded."""


class RefusedCommandError(SafetyStopError):
    """A command over a safety limit, refused before it reached the device."""


@dataclass(frozen=True)
class SafetyLimits:
    """What the supervisor lets through; the defaults suit the paper's cell (a UR5e over a
    desk-top stack). ``workspace_*``: the box (base frame, m) the end effector must stay
    in; ``stream_timeout_s``: how long one read of any device may take."""

    max_speed_m_s: float = 0.25
    max_rot_speed_rad_s: float = 1.0
    max_tip_speed_rad_s: float = 2 * math.pi
    max_grip_force_n: float = 60.0
    max_wrist_force_n: float = 60.0  # the UR5e's own protective stop is at 150 N
    workspace_min: tuple[float, float, float] = (-1.0, -1.0, -0.2)
    workspace_max: tuple[float, float, float] = (1.0, 1.0, 1.2)
    stream_timeout_s: float = 0.5

    def __post_init__(self) -> None:
        for name in (
            "max_speed_m_s",
            "max_rot_speed_rad_s",
            "max_tip_speed_rad_s",
            "max_grip_force_n",
            "max_wrist_force_n",
            "stream_timeout_s",
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidInputError(f"SafetyLimits.{name} must be a positive number, got {v!r}")
        lo, hi = np.asarray(self.workspace_min, float), np.asarray(self.workspace_max, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite([lo, hi])) or np.any(lo >= hi):
            raise InvalidInputError(
                f"SafetyLimits workspace must be a box with min < max per axis, got {lo} .. {hi}"
            )


T = TypeVar("T")


class _Guard(Wrapped):
    """Every read timed and turned into a named stop on failure."""

    def __init__(self, name: str, inner: Device, limits: SafetyLimits) -> None:
        super().__init__(inner)
        self.name, self.limits = name, limits

    def _watch(self, read: Callable[[], T]) -> T:
        t0 = time.monotonic()
        try:
            value = read()
        except ProtectiveStopError:
            raise
        except RotipbotError as exc:
            raise SafetyStopError(f"{self.name}: stream lost ({exc})") from exc
        took = time.monotonic() - t0
        if took > self.limits.stream_timeout_s:
            raise SafetyStopError(
                f"{self.name}: a read took {took:.2f} s (watchdog {self.limits.stream_timeout_s:.2f} s)"
            )
        return value

    def _command(self, send: Callable[[], None]) -> None:
        try:
            send()
        except ProtectiveStopError:
            raise
        except RotipbotError as exc:
            if isinstance(exc, InvalidInputError):
                raise  # the strategy's own mistake, reported as it is
            raise SafetyStopError(f"{self.name}: command failed ({exc})") from exc


class GuardedArm(_Guard, Arm):
    inner: Arm

    def read(self) -> ArmState:
        state = self._watch(self.inner.read)
        if state.protective_stop:
            raise ProtectiveStopError(f"{self.name}: the controller reports a protective or emergency stop")
        return state

    @property
    def protective_stopped(self) -> bool:
        return self.read().protective_stop

    def at_target(self, tol: float = 1e-5) -> bool:
        return self._watch(lambda: self.inner.at_target(tol))

    def send_pose(self, T_W_E: NDArray[np.float64]) -> None:
        T = np.asarray(T_W_E, np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise RefusedCommandError(f"{self.name}: pose command must be a finite 4x4 transform")
        lo, hi = np.asarray(self.limits.workspace_min), np.asarray(self.limits.workspace_max)
        if np.any(T[:3, 3] < lo) or np.any(T[:3, 3] > hi):
            raise RefusedCommandError(
                f"{self.name}: pose {np.round(T[:3, 3], 3).tolist()} m is outside the workspace "
                f"{lo.tolist()} .. {hi.tolist()}"
            )
        self._command(lambda: self.inner.send_pose(T))

    def send_twist(self, twist: NDArray[np.float64]) -> None:
        v = np.asarray(twist, np.float64)
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise RefusedCommandError(f"{self.name}: twist must be 6 finite numbers")
        if np.linalg.norm(v[:3]) > self.limits.max_speed_m_s:
            raise RefusedCommandError(
                f"{self.name}: twist of {np.linalg.norm(v[:3]):.3f} m/s is over the "
                f"{self.limits.max_speed_m_s} m/s limit"
            )
        if np.linalg.norm(v[3:]) > self.limits.max_rot_speed_rad_s:
            raise RefusedCommandError(
                f"{self.name}: twist of {np.linalg.norm(v[3:]):.3f} rad/s is over the "
                f"{self.limits.max_rot_speed_rad_s} rad/s limit"
            )
        self._command(lambda: self.inner.send_twist(v))


class GuardedGripper(_Guard, Gripper):
    inner: Gripper

    def read(self) -> GripperState:
        return self._watch(self.inner.read)

    def send(self, width: float, force_limit: float | None = None) -> None:
        if (
            force_limit is None
            or not math.isfinite(force_limit)
            or force_limit > self.limits.max_grip_force_n
        ):
            raise RefusedCommandError(
                f"{self.name}: grip force limit {force_limit} N is not within the "
                f"{self.limits.max_grip_force_n} N limit"
            )
        self._command(lambda: self.inner.send(width, force_limit))


class GuardedTipMotor(_Guard, TipMotor):
    inner: TipMotor

    def read(self) -> TipMotorState:
        return self._watch(self.inner.read)

    def send_velocity(self, velocity: float) -> None:
        if not math.isfinite(velocity) or abs(velocity) > self.limits.max_tip_speed_rad_s:
            raise RefusedCommandError(
                f"{self.name}: tip speed {velocity} rad/s is over the "
                f"{self.limits.max_tip_speed_rad_s:.2f} rad/s limit"
            )
        self._command(lambda: self.inner.send_velocity(velocity))

    def hold(self) -> None:
        self._command(self.inner.hold)


class GuardedWrench(_Guard, WrenchSensor):
    inner: WrenchSensor

    def read(self) -> NDArray[np.float64]:
        w = np.asarray(self._watch(self.inner.read), np.float64)
        f = float(np.linalg.norm(w[:3]))
        if not math.isfinite(f):
            raise SafetyStopError(f"{self.name}: the wrist wrench is not finite")
        if f > self.limits.max_wrist_force_n:
            raise SafetyStopError(
                f"{self.name}: wrist force {f:.1f} N is over the {self.limits.max_wrist_force_n} N limit"
            )
        return w


class GuardedTactile(_Guard, TactileSensor):
    """Only turns driver failures into named stops: a dropped, frozen or dark stream is the
    episode's to judge, since it knows when frames must arrive."""

    inner: TactileSensor

    def read(self) -> TactileFrame | None:
        return self._watch(self.inner.read)


class GuardedCamera(_Guard, RGBDCamera):
    inner: RGBDCamera

    def read(self) -> RGBDFrame:
        return self._watch(self.inner.read)


def supervise(rig: Rig, limits: SafetyLimits = SafetyLimits()) -> Rig:
    """The same rig with every device behind its guard."""
    return Rig(
        clock=rig.clock,
        arm=GuardedArm("arm", rig.arm, limits),
        gripper=GuardedGripper("gripper", rig.gripper, limits),
        motors={n: GuardedTipMotor(f"tip motor ({n})", m, limits) for n, m in rig.motors.items()},
        tactile={n: GuardedTactile(f"tactile camera ({n})", s, limits) for n, s in rig.tactile.items()},
        camera=GuardedCamera("RGB-D camera", rig.camera, limits),
        wrench=GuardedWrench("wrist wrench", rig.wrench, limits),
        calibration=rig.calibration,
    )


def safe_stop(rig: Rig) -> list[str]:
    """Stop the arm and hold both tips, each on its own (one failing does not keep the
    others from stopping); the gripper keeps what it holds. Returns what could not be done."""
    problems = []
    steps: list[tuple[str, Callable[[], None]]] = [("arm", lambda: rig.arm.send_twist(np.zeros(6)))]
    steps += [(f"tip motor ({n})", m.hold) for n, m in rig.motors.items()]
    for name, step in steps:
        try:
            step()
        except SafetyStopError as exc:  # the command did not get through
            problems.append(f"{name}: {exc}")
        except ProtectiveStopError:  # the arm refuses commands because it has stopped already
            pass
        except RotipbotError as exc:
            problems.append(f"{name}: {exc}")
    return problems


__all__ = [
    "RefusedCommandError",
    "SafetyLimits",
    "SafetyStopError",
    "safe_stop",
    "supervise",
]
