"""The smallest stand-in for a UR controller's network ports that ur-rtde's receive interface
and dashboard client need, each in its own process on the loopback, bounded in time:

- RTDE (port 30004, protocol version 2): version negotiation, controller version, output
  recipe set-up (the types answered from the variables' names), start/pause, and data
  packages at up to 125 Hz from a shared robot state;
- the dashboard server (port 29999): a line protocol, enough for the safety status and
  unlocking a protective stop.

The robot state lives in shared memory so a test (or a control stand-in) can move the TCP,
push on the wrist, script a protective stop or drop every connection.
"""

from __future__ import annotations

import multiprocessing as mp
import socket
import struct
import threading
import time
from typing import Any

RTDE_PORT, DASHBOARD_PORT = 30004, 29999
SAFETY_NORMAL, SAFETY_PROTECTIVE = 1, 3
PROTECTIVE_BIT = 1 << 2  # safety_status_bits: protective stopped


def _type_of(name: str) -> str:
    """The RTDE type of an output variable, from its name (the guide's naming is regular)."""
    if name in ("timestamp", "speed_scaling", "target_speed_fraction", "actual_momentum"):
        return "DOUBLE"
    if name.startswith("output_int_register") or name.startswith("input_int_register"):
        return "INT32"
    if name.startswith("output_double_register") or name.startswith("input_double_register"):
        return "DOUBLE"
    if (
        name in ("robot_mode", "safety_mode", "runtime_state")
        or name.endswith("_mode")
        and "joint" not in name
    ):
        return "INT32"
    if name.endswith("_bits") or name == "robot_status_bits":
        return "UINT32" if "digital" not in name else "UINT64"
    if name == "joint_mode":
        return "VECTOR6INT32"
    if name in ("actual_tool_accelerometer", "payload_cog", "elbow_position", "elbow_velocity"):
        return "VECTOR3D"
    if (
        name.startswith("standard_analog")
        or name.startswith("tool_analog")
        or name
        in (
            "actual_main_voltage",
            "actual_robot_voltage",
            "actual_robot_current",
            "payload",
            "actual_execution_time",
            "tool_output_current",
            "tool_temperature",
        )
    ):
        return "DOUBLE"
    if name in ("payload_inertia",):
        return "VECTOR6D"
    return "VECTOR6D"  # q, qd, qdd, currents, moments, TCP pose, speed and force, temperatures


_PACK = {
    "DOUBLE": ">d",
    "INT32": ">i",
    "UINT32": ">I",
    "UINT64": ">Q",
    "UINT8": ">B",
    "BOOL": ">?",
    "VECTOR3D": ">3d",
    "VECTOR6D": ">6d",
    "VECTOR6INT32": ">6i",
    "VECTOR6UINT32": ">6I",
}


class SharedState:
    """What the fake controller reports, in shared memory."""

    def __init__(self, ctx: Any) -> None:
        self.pose = ctx.Array("d", [0.4, 0.0, 0.3, 3.14159265, 0.0, 0.0])
        self.force = ctx.Array("d", 6)
        self.safety_mode = ctx.Value("i", SAFETY_NORMAL)
        self.drop = ctx.Value("i", 0)  # bumped: every open connection is closed
        self.unlocks = ctx.Value("i", 0)
        self.packages = ctx.Value("i", 0)

    def value(self, name: str, t: float) -> Any:
        if name == "timestamp":
            return t
        if name == "actual_TCP_pose" or name == "target_TCP_pose":
            return tuple(self.pose[:])
        if name == "actual_TCP_force" or name == "ft_raw_wrench":
            return tuple(self.force[:])
        if name == "safety_mode":
            return self.safety_mode.value
        if name == "safety_status_bits":
            return PROTECTIVE_BIT if self.safety_mode.value == SAFETY_PROTECTIVE else 1
        if name == "robot_mode":
            return 7  # running
        if name == "runtime_state":
            return 1  # stopped (no program): the receive side does not care
        if name == "robot_status_bits":
            return 0b11  # power on, program not running
        t_ = _type_of(name)
        return (
            (0.0,) * 6
            if t_ == "VECTOR6D"
            else (0.0,) * 3
            if t_ == "VECTOR3D"
            else (0,) * 6
            if "VECTOR6" in t_
            else 0
        )


def _send(conn: socket.socket, kind: int, payload: bytes = b"") -> None:
    conn.sendall(struct.pack(">HB", 3 + len(payload), kind) + payload)


def _recv(conn: socket.socket) -> tuple[int, bytes]:
    head = b""
    while len(head) < 3:
        chunk = conn.recv(3 - len(head))
        if not chunk:
            raise ConnectionError
        head += chunk
    size, kind = struct.unpack(">HB", head)
    body = b""
    while len(body) < size - 3:
        chunk = conn.recv(size - 3 - len(body))
        if not chunk:
            raise ConnectionError
        body += chunk
    return kind, body


def _rtde_client(conn: socket.socket, state: SharedState, t0: float) -> None:
    recipe: list[str] = []
    period, streaming = 1 / 125, False
    drop = state.drop.value
    conn.settimeout(0.002)
    next_t = time.monotonic()
    try:
        while state.drop.value == drop:
            try:
                kind, body = _recv(conn)
            except TimeoutError:
                kind = 0
            if kind == ord("V"):
                _send(conn, ord("V"), struct.pack(">B", 1))
            elif kind == ord("v"):
                _send(conn, ord("v"), struct.pack(">IIII", 5, 11, 0, 0))
            elif kind == ord("O"):
                freq = struct.unpack(">d", body[:8])[0]
                period = 1 / min(max(freq, 1.0), 125.0)
                recipe = body[8:].decode().split(",")
                _send(conn, ord("O"), struct.pack(">B", 1) + ",".join(map(_type_of, recipe)).encode())
            elif kind == ord("I"):
                names = body.decode().split(",")
                _send(conn, ord("I"), struct.pack(">B", 2) + ",".join(map(_type_of, names)).encode())
            elif kind == ord("S"):
                streaming = True
                _send(conn, ord("S"), struct.pack(">B", 1))
            elif kind == ord("P"):
                streaming = False
                _send(conn, ord("P"), struct.pack(">B", 1))
            if streaming and time.monotonic() >= next_t:
                next_t = time.monotonic() + period
                t = time.monotonic() - t0
                out = struct.pack(">B", 1)
                for name in recipe:
                    v = state.value(name, t)
                    out += struct.pack(_PACK[_type_of(name)], *(v if isinstance(v, tuple) else (v,)))
                _send(conn, ord("U"), out)
                state.packages.value += 1
    except (ConnectionError, OSError):
        pass
    finally:
        conn.close()


def _dashboard_client(conn: socket.socket, state: SharedState) -> None:
    drop = state.drop.value
    conn.settimeout(0.05)
    conn.sendall(b"Connected: Universal Robots Dashboard Server\n")
    buf = b""
    try:
        while state.drop.value == drop:
            try:
                chunk = conn.recv(256)
            except TimeoutError:
                continue
            if not chunk:
                return
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                cmd = line.decode().strip()
                if cmd == "unlock protective stop":
                    state.safety_mode.value = SAFETY_NORMAL
                    state.unlocks.value += 1
                    answer = "Protective stop releasing"
                elif cmd in ("safetystatus", "safetymode"):
                    mode = "PROTECTIVE_STOP" if state.safety_mode.value == SAFETY_PROTECTIVE else "NORMAL"
                    answer = f"Safetystatus: {mode}"
                elif cmd == "robotmode":
                    answer = "Robotmode: RUNNING"
                elif cmd == "is in remote control":
                    answer = "true"
                else:
                    answer = f"could not understand: '{cmd}'"
                conn.sendall(answer.encode() + b"\n")
    except (ConnectionError, OSError):
        pass
    finally:
        conn.close()


def _serve(state: SharedState, port: int, handler: Any, lifetime_s: float) -> None:
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", port))
    srv.listen(4)
    srv.settimeout(0.1)
    t0 = time.monotonic()
    while time.monotonic() - t0 < lifetime_s:
        try:
            conn, _ = srv.accept()
        except TimeoutError:
            continue
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        args = (conn, state, t0) if handler is _rtde_client else (conn, state)
        threading.Thread(target=handler, args=args, daemon=True).start()
    srv.close()


class FakeURController:
    """The two ports in two processes; ``with FakeURController() as ur: ur.state.pose[:] = ...``."""

    def __init__(self, lifetime_s: float = 60.0) -> None:
        ctx = mp.get_context("spawn")
        self.state = SharedState(ctx)
        self.procs = [
            ctx.Process(target=_serve, args=(self.state, port, handler, lifetime_s), daemon=True)
            for port, handler in ((RTDE_PORT, _rtde_client), (DASHBOARD_PORT, _dashboard_client))
        ]

    def __enter__(self) -> FakeURController:
        for p in self.procs:
            p.start()
        t_end = time.monotonic() + 10.0
        for port in (RTDE_PORT, DASHBOARD_PORT):  # both listening before the test connects
            while True:
                try:
                    socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                    break
                except OSError:
                    if time.monotonic() > t_end:
                        raise
                    time.sleep(0.05)
        return self

    def drop_connections(self) -> None:
        self.state.drop.value += 1

    def __exit__(self, *exc: object) -> None:
        for p in self.procs:
            p.terminate()
            p.join(timeout=2.0)
