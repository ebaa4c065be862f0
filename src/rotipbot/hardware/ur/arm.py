"""The UR5e through ur-rtde: Cartesian streaming at the controller's rate, with the checks a
lab needs before it lets software move an arm.

A thread runs at ``frequency_hz`` (500 Hz on an e-Series). Each cycle it reads the safety
state (a protective or emergency stop ends streaming and is reported by every later call;
recovery is an operator's act, never automatic), the wrist force (a software stop below the
controller's own limit), then moves the streamed set-point towards the target by at most one
step of the speed caps (``servoL``), or streams a twist (``speedL``) that stops by itself
when no new one arrives within the dead-man time. The controller's watchdog is kicked each
cycle, so a dead thread stops the arm too.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from rotipbot.exceptions import InvalidInputError, InvalidPoseError, RotipbotError
from rotipbot.hardware.interfaces import Arm, ArmState, ProtectiveStopError, WrenchSensor

SAFETY_STOPS = {
    3: "protective stop",
    6: "emergency stop (robot)",
    7: "emergency stop (system)",
    8: "violation",
    9: "fault",
}


class ArmError(RotipbotError):
    """The arm cannot be reached or stopped streaming."""


def pose_to_matrix(v: Any) -> NDArray[np.float64]:
    """UR pose (x, y, z, rx, ry, rz; axis-angle) -> 4x4."""
    v = np.asarray(v, np.float64)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(v[3:6]).as_matrix()
    T[:3, 3] = v[:3]
    return T


def matrix_to_pose(T: NDArray[np.float64]) -> list[float]:
    return [*map(float, T[:3, 3]), *map(float, Rotation.from_matrix(T[:3, :3]).as_rotvec())]


@dataclass(frozen=True)
class URConfig:
    host: str
    frequency_hz: float = 500.0
    max_speed_m_s: float = 0.1  # set-point speed cap while streaming poses
    max_rot_speed_rad_s: float = 0.5
    acceleration_m_s2: float = 0.5  # for speedL
    lookahead_s: float = 0.1
    gain: float = 300.0
    deadman_s: float = 0.1  # a twist older than this stops the arm
    max_force_n: float = 80.0  # software wrist-force stop, below the controller's 150 N
    min_reach_m: float = 0.15  # from the base axis: the arm's singular core
    max_reach_m: float = 0.80  # the UR5e reaches 0.85 m
    min_z_m: float = -0.05  # below the base's plane: the table

    def __post_init__(self) -> None:
        if not self.host:
            raise InvalidInputError("the UR needs its controller's host name or IP")
        if not 10.0 <= self.frequency_hz <= 500.0:
            raise InvalidInputError(f"frequency_hz must be 10..500, got {self.frequency_hz}")
        if not 0 < self.max_speed_m_s <= 1.0 or not 0 < self.max_rot_speed_rad_s <= 3.0:
            raise InvalidInputError("speed caps must be positive, at most 1 m/s and 3 rad/s")
        if not 0 < self.max_force_n < 150.0:
            raise InvalidInputError(
                f"max_force_n must be below the controller's 150 N, got {self.max_force_n}"
            )
        if not 0 <= self.min_reach_m < self.max_reach_m <= 0.85:
            raise InvalidInputError(
                f"need 0 <= min_reach_m < max_reach_m <= 0.85, got {self.min_reach_m}, {self.max_reach_m}"
            )


class URArm(Arm):
    def __init__(self, config: URConfig, control: Any = None, receive: Any = None) -> None:
        self.config = config
        self._c, self._r = control, receive
        self._own_control = control is None  # made here: released on disconnect, made anew on connect
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._mode: str | None = None  # "pose" or "twist"
        self._target: NDArray[np.float64] | None = None
        self._setpoint: NDArray[np.float64] | None = None
        self._twist = np.zeros(6)
        self._twist_t = 0.0
        self.stopped: str | None = None  # why streaming ended (safety or force), for every later call
        self.cycles = 0

    @property
    def is_connected(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def connect(self) -> None:
        if self.is_connected:
            return
        if self._c is None or self._r is None:
            try:
                import rtde_control
                import rtde_receive
            except ImportError as exc:  # pragma: no cover
                raise ArmError("the UR driver needs ur-rtde: pip install 'rotipbot[hardware]'") from exc
            try:
                self._r = self._r or rtde_receive.RTDEReceiveInterface(self.config.host)
                self._c = self._c or rtde_control.RTDEControlInterface(self.config.host)
            except RuntimeError as exc:
                raise ArmError(
                    f"cannot reach the UR at {self.config.host}: {exc} (remote control on? see docs/hardware.md)"
                ) from exc
        if not self._receiving():  # connecting again after a lost stream is the operator's act
            try:
                self._r.reconnect()
            except RuntimeError as exc:
                raise ArmError(f"cannot reach the UR's RTDE stream at {self.config.host}: {exc}") from exc
        self.stopped = None  # judged afresh: a stop that still holds is found again now
        self._check_safety()
        self._c.setWatchdog(max(10.0, self.config.frequency_hz / 10))
        self._setpoint = pose_to_matrix(self._r.getActualTCPPose())
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="ur-servo", daemon=True)
        self._thread.start()

    def _receiving(self) -> bool:
        is_connected = getattr(self._r, "isConnected", None)  # ur-rtde's; stand-ins may lack it
        return bool(is_connected()) if is_connected is not None else True

    def _check_safety(self) -> None:
        if not self._receiving():
            self.stopped = self.stopped or "the controller's RTDE stream was lost"
            return
        mode = int(self._r.getSafetyMode())
        if self._r.isProtectiveStopped() or mode in SAFETY_STOPS:
            self.stopped = SAFETY_STOPS.get(mode, "protective stop")

    def _run(self) -> None:
        c, dt = self.config, 1.0 / self.config.frequency_hz
        next_t = time.monotonic()
        while not self._stop.is_set():
            self._check_safety()
            force = float(np.linalg.norm(np.asarray(self._r.getActualTCPForce(), float)[:3]))
            if self.stopped is None and force > c.max_force_n:
                self.stopped = f"wrist force {force:.0f} N above the {c.max_force_n:.0f} N limit"
            if self.stopped is not None:
                self._c.servoStop()
                self._c.speedStop()
                return
            with self._lock:
                mode, target, twist, age = (
                    self._mode,
                    self._target,
                    self._twist.copy(),
                    time.monotonic() - self._twist_t,
                )
            if mode == "twist":
                if age > c.deadman_s:
                    self._c.speedStop()
                    with self._lock:
                        self._mode = None
                else:
                    self._c.speedL(list(map(float, twist)), c.acceleration_m_s2, dt)
            elif mode == "pose" and target is not None and self._setpoint is not None:
                self._setpoint = self._step(self._setpoint, target, dt)
                self._c.servoL(matrix_to_pose(self._setpoint), 0.0, 0.0, dt, c.lookahead_s, c.gain)
            self._c.kickWatchdog()
            self.cycles += 1
            next_t += dt
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def _step(self, S: NDArray[np.float64], T: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
        """The set-point moved towards the target by at most one cycle of the speed caps."""
        c = self.config
        dp = T[:3, 3] - S[:3, 3]
        n = np.linalg.norm(dp)
        p = S[:3, 3] + (dp if n <= c.max_speed_m_s * dt else dp / n * c.max_speed_m_s * dt)
        dR = Rotation.from_matrix(T[:3, :3] @ S[:3, :3].T).as_rotvec()
        a = np.linalg.norm(dR)
        step = dR if a <= c.max_rot_speed_rad_s * dt else dR / a * c.max_rot_speed_rad_s * dt
        out = np.eye(4)
        out[:3, :3] = Rotation.from_rotvec(step).as_matrix() @ S[:3, :3]
        out[:3, 3] = p
        return out

    def _require_moving(self) -> None:
        self._require_connected_or_stopped()
        if self.stopped is not None:
            raise ProtectiveStopError(
                f"the arm stopped ({self.stopped}); check the cell, then recover on the teach pendant"
            )

    def _require_connected_or_stopped(self) -> None:
        if self._thread is None:
            self._require_connected()

    def read(self) -> ArmState:
        self._require_connected_or_stopped()
        pose = pose_to_matrix(self._r.getActualTCPPose())
        return ArmState(
            pose=pose,
            twist=np.asarray(self._r.getActualTCPSpeed(), float),
            protective_stop=self.stopped is not None,
        )

    def tcp_wrench_base(self) -> NDArray[np.float64]:
        """(force, torque) at the TCP, along the base frame's axes, as the controller reports it."""
        self._require_connected_or_stopped()
        return np.asarray(self._r.getActualTCPForce(), np.float64)

    def at_target(self, tol: float = 1e-5) -> bool:
        with self._lock:
            target = self._target if self._mode == "pose" else None
        if target is None:
            return True
        T = self.read().pose
        ang = np.linalg.norm(Rotation.from_matrix(target[:3, :3] @ T[:3, :3].T).as_rotvec())
        return bool(np.linalg.norm(T[:3, 3] - target[:3, 3]) < max(tol, 1e-4) and ang < 1e-3)

    def _check_reach(self, T: NDArray[np.float64]) -> None:
        c, p = self.config, T[:3, 3]
        radial = math.hypot(p[0], p[1])
        if not (c.min_reach_m <= radial <= c.max_reach_m) or p[2] < c.min_z_m or np.linalg.norm(p) > 0.85:
            raise InvalidPoseError(
                f"pose at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m is outside the arm's workspace"
            )

    def send_pose(self, T_W_E: NDArray[np.float64]) -> None:
        self._require_moving()
        T = np.asarray(T_W_E, np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise InvalidPoseError(f"target must be a finite 4x4 pose, got shape {T.shape}")
        self._check_reach(T)
        with self._lock:
            if self._mode != "pose":
                self._setpoint = pose_to_matrix(self._r.getActualTCPPose())
            self._mode, self._target = "pose", T.copy()

    def send_twist(self, twist: NDArray[np.float64]) -> None:
        self._require_moving()
        v = np.asarray(twist, np.float64)
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise InvalidInputError(f"twist must be 6 finite numbers (v, w), got {v!r}")
        c = self.config
        lin, ang = float(np.linalg.norm(v[:3])), float(np.linalg.norm(v[3:]))
        v = np.concatenate(
            [
                v[:3] * min(1.0, c.max_speed_m_s / lin) if lin else v[:3],
                v[3:] * min(1.0, c.max_rot_speed_rad_s / ang) if ang else v[3:],
            ]
        )
        with self._lock:
            self._mode, self._target, self._twist, self._twist_t = "twist", None, v, time.monotonic()

    def disconnect(self) -> None:
        """Stop streaming and the arm, then release the interfaces."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._thread = None
        if self._c is not None:
            self._c.servoStop()
            self._c.speedStop()
            self._c.stopScript()
            if self._own_control:  # the control script has ended: a new interface uploads it again
                self._c.disconnect()
                self._c = None


class URWrench(WrenchSensor):
    """The e-Series' built-in wrist F/T, read through the arm's receive interface and turned
    from the base frame's axes into the end-effector frame."""

    def __init__(self, arm: URArm) -> None:
        self.arm = arm

    @property
    def is_connected(self) -> bool:
        return self.arm.is_connected

    def connect(self) -> None:
        self.arm.connect()

    def disconnect(self) -> None:
        """The arm owns the connection."""

    def read(self) -> NDArray[np.float64]:
        w = self.arm.tcp_wrench_base()
        R = self.arm.read().pose[:3, :3]
        return np.concatenate([R.T @ w[:3], R.T @ w[3:]])


def unlock_protective_stop(
    host: str, receive: Any = None, dashboard: Any = None, timeout_s: float = 5.0
) -> str:
    """Release a protective stop through the dashboard server, as an operator's explicit act
    (``rotipbot robot unlock``) after checking the cell; never done by the driver itself.
    An emergency stop, a violation or a fault needs the teach pendant and is refused."""
    try:
        if receive is None:
            import rtde_receive

            receive = rtde_receive.RTDEReceiveInterface(host)
        if dashboard is None:
            import dashboard_client

            dashboard = dashboard_client.DashboardClient(host)
            dashboard.connect()
    except ImportError as exc:  # pragma: no cover
        raise ArmError("unlocking needs ur-rtde: pip install 'rotipbot[hardware]'") from exc
    except RuntimeError as exc:
        raise ArmError(f"cannot reach the UR at {host}: {exc}") from exc
    mode = int(receive.getSafetyMode())
    if mode != 3 and not receive.isProtectiveStopped():
        if mode in SAFETY_STOPS:
            raise ArmError(f"the arm is in {SAFETY_STOPS[mode]}: recover on the teach pendant")
        return "no protective stop to release"
    dashboard.unlockProtectiveStop()
    t_end = time.monotonic() + timeout_s
    while receive.isProtectiveStopped() or int(receive.getSafetyMode()) == 3:
        if time.monotonic() > t_end:
            raise ArmError(f"the protective stop was not released within {timeout_s:.0f} s")
        time.sleep(0.02)
    return "protective stop released"
