"""The smallest stand-in for ur-rtde's two interfaces, with a first-order arm behind them:
``servoL`` set-points are tracked, ``speedL`` twists integrated, and a protective stop or a
wrist force can be scripted. It checks the driver's logic (caps, dead-man, stops, frames);
``fakes.rtde`` puts ur-rtde's own receive interface and dashboard client on the wire."""

from __future__ import annotations

import threading
import time

import numpy as np
from scipy.spatial.transform import Rotation


class FakeUR:
    def __init__(self, pose=(0.4, 0.0, 0.3, np.pi, 0.0, 0.0)) -> None:
        self.pose = np.array(pose, float)
        self.twist = np.zeros(6)
        self.force = np.zeros(6)
        self.safety_mode = 1  # normal
        self.servo_calls: list[list[float]] = []
        self.speed_calls = 0
        self.stops = 0
        self.watchdog_kicks = 0
        self.t = time.monotonic()
        self.lock = threading.Lock()

    def _advance(self) -> None:
        now = time.monotonic()
        dt, self.t = now - self.t, now
        self.pose[:3] += self.twist[:3] * dt
        R = Rotation.from_rotvec(self.twist[3:] * dt) * Rotation.from_rotvec(self.pose[3:])
        self.pose[3:] = R.as_rotvec()

    # receive interface
    def getActualTCPPose(self):
        with self.lock:
            self._advance()
            return list(self.pose)

    def getActualTCPSpeed(self):
        return list(self.twist)

    def getActualTCPForce(self):
        return list(self.force)

    def getSafetyMode(self):
        return self.safety_mode

    def isProtectiveStopped(self):
        return self.safety_mode == 3

    # control interface
    def setWatchdog(self, hz):
        return True

    def kickWatchdog(self):
        self.watchdog_kicks += 1
        return True

    def servoL(self, pose, speed, acc, dt, lookahead, gain):
        with self.lock:
            self._advance()
            self.servo_calls.append(list(pose))
            self.pose = np.array(pose, float)  # tracks the set-point exactly
            self.twist = np.zeros(6)
        return True

    def speedL(self, xd, acc, t):
        with self.lock:
            self._advance()
            self.twist = np.array(xd, float)
            self.speed_calls += 1
        return True

    def servoStop(self, a=10.0):
        self.stops += 1
        return True

    def speedStop(self, a=10.0):
        with self.lock:
            self._advance()
            self.twist = np.zeros(6)
        self.stops += 1
        return True

    def stopScript(self):
        return True
