"""The smallest stand-in for a UR controller's network ports that ur-rtde's receive and
control interfaces and its dashboard client need, each in its own process on the loopback,
bounded in time:

- RTDE (port 30004, protocol version 2): version negotiation, controller version, output and
  input recipe set-up (the types answered from the variables' names), start/pause, data
  packages at up to 125 Hz from a shared robot state, and the input packages the control
  interface writes its commands with;
- the script server (port 30003): takes the control interface's URScript and then plays the
  part of that script: ready/done on ``output_int_register_0`` as the script signals them,
  and the commands the driver uses acted on (servoL sets the TCP, speedL moves it at the
  commanded twist, servoStop / speedStop halt it, stopScript ends the program);
- the dashboard server (port 29999): a line protocol, enough for the control interface's
  start-up questions, the safety status and unlocking a protective stop.

The robot state lives in shared memory so a test can move the TCP, push on the wrist,
script a protective stop or cut the RTDE streams the receive side reads (``drop_streams``;
the control interface's connection is spared: ur-rtde 1.6.1's own reconnect thread crashes
the process when that one is cut).
"""

from __future__ import annotations

import multiprocessing as mp
import socket
import struct
import threading
import time
from typing import Any

RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT = 30004, 29999, 30003
SAFETY_NORMAL, SAFETY_PROTECTIVE = 1, 3
PROTECTIVE_BIT = 1 << 2  # safety_status_bits: protective stopped
# the control script's command numbers (ur-rtde 1.6's rtde_control.script) and those it acts
# on at once, signalling ready again, rather than done
SERVOL, SPEEDL, SPEED_STOP, SERVO_STOP, STOP_SCRIPT = 24, 10, 15, 16, 255
REALTIME = {24, 11, 9, 10, 6, 25, 26, 27, 38, 58}
READY, DONE = 1, 2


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
        self.drop = ctx.Value("i", 0)  # bumped: every open receive-side RTDE stream is closed
        self.unlocks = ctx.Value("i", 0)
        self.packages = ctx.Value("i", 0)
        self.program_running = ctx.Value("i", 0)
        self.out_int = ctx.Array("i", 48)
        self.speed = ctx.Array("d", 6)  # the twist speedL set, base frame
        self.speed_t = ctx.Value("d", 0.0)  # when the pose last took the twist in
        self.commands = ctx.Array("i", 256)  # how often each script command arrived

    def tcp_pose(self) -> tuple[float, ...]:
        """The TCP, moved on by the commanded twist since it was last read (not while stopped)."""
        with self.pose.get_lock():
            now = time.monotonic()
            if self.safety_mode.value == SAFETY_NORMAL and any(self.speed[:]):
                dt = now - self.speed_t.value
                self.pose[:] = [p + v * dt for p, v in zip(self.pose[:], self.speed[:])]
            self.speed_t.value = now
            return tuple(self.pose[:])

    def command(self, cmd: int, doubles: list[float]) -> None:
        """What the control script does with a command; then ready (or done) as it signals."""
        if not self.program_running.value:
            return
        self.commands[cmd] += 1
        if cmd in (SERVOL, SPEEDL, SPEED_STOP, SERVO_STOP):
            self.tcp_pose()  # the twist so far is in the pose
            self.speed[:] = doubles[:6] if cmd == SPEEDL else [0.0] * 6
            if cmd == SERVOL:
                self.pose[:] = doubles[:6]
        if cmd == STOP_SCRIPT:
            self.program_running.value = 0
        self.out_int[0] = READY if cmd == 0 or cmd in REALTIME else DONE

    def value(self, name: str, t: float) -> Any:
        if name == "timestamp":
            return t
        if name == "actual_TCP_pose" or name == "target_TCP_pose":
            return self.tcp_pose()
        if name == "actual_TCP_force" or name == "ft_raw_wrench":
            return tuple(self.force[:])
        if name == "safety_mode":
            return self.safety_mode.value
        if name == "safety_status_bits":
            return PROTECTIVE_BIT if self.safety_mode.value == SAFETY_PROTECTIVE else 1
        if name == "robot_mode":
            return 7  # running
        if name == "runtime_state":
            return 2 if self.program_running.value else 1
        if name == "robot_status_bits":
            return 0b11 if self.program_running.value else 0b01
        if name.startswith("output_int_register_"):
            return self.out_int[int(name.rsplit("_", 1)[1])]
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
    inputs: list[list[str]] = []
    period, streaming = 1 / 125, False
    drop, control = state.drop.value, False  # control: the connection set up inputs
    conn.settimeout(0.002)
    next_t = time.monotonic()
    try:
        while state.drop.value == drop or control:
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
                names = [n for n in body.decode().split(",") if n]
                inputs.append(names)
                control = True
                _send(
                    conn, ord("I"), struct.pack(">B", len(inputs)) + ",".join(map(_type_of, names)).encode()
                )
            elif kind == ord("U"):  # the control interface writes a command into the input registers
                names, off, regs = inputs[body[0] - 1], 1, {}
                for name in names:
                    fmt = _PACK[_type_of(name)]
                    regs[name] = struct.unpack(fmt, body[off : off + struct.calcsize(fmt)])
                    off += struct.calcsize(fmt)
                doubles = [regs.get(f"input_double_register_{k}", (0.0,))[0] for k in range(24)]
                state.command(regs.get("input_int_register_0", (0,))[0], doubles)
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
    conn.settimeout(0.05)
    conn.sendall(b"Connected: Universal Robots Dashboard Server\n")
    buf = b""
    try:
        while True:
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
                elif cmd == "PolyscopeVersion":
                    answer = "URSoftware 5.11.0.108249 (Dec 01 2021)"
                elif cmd == "get serial number":
                    answer = "20195500001"
                elif cmd == "running":
                    answer = f"Program running: {'true' if state.program_running.value else 'false'}"
                elif cmd == "stop":
                    state.program_running.value = 0
                    answer = "Stopped"
                else:
                    answer = f"could not understand: '{cmd}'"
                conn.sendall(answer.encode() + b"\n")
    except (ConnectionError, OSError):
        pass
    finally:
        conn.close()


def _script_client(conn: socket.socket, state: SharedState) -> None:
    """Takes the control script; once a whole one has arrived the program runs and, as the
    script does first, signals that it is ready for a command."""
    data = b""
    conn.settimeout(0.05)
    try:
        while True:
            try:
                chunk = conn.recv(65536)
            except TimeoutError:
                if b"def rtde_control" in data and data.rstrip().endswith(b"end"):
                    state.out_int[0] = READY
                    state.program_running.value = 1
                    data = b""
                continue
            if not chunk:
                return
            data += chunk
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
            for port, handler in (
                (RTDE_PORT, _rtde_client),
                (DASHBOARD_PORT, _dashboard_client),
                (SCRIPT_PORT, _script_client),
            )
        ]

    def __enter__(self) -> FakeURController:
        for p in self.procs:
            p.start()
        t_end = time.monotonic() + 10.0
        for port in (RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT):  # all listening before the test connects
            while True:
                try:
                    socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                    break
                except OSError:
                    if time.monotonic() > t_end:
                        raise
                    time.sleep(0.05)
        return self

    def drop_streams(self) -> None:
        self.state.drop.value += 1

    def __exit__(self, *exc: object) -> None:
        for p in self.procs:
            p.terminate()
            p.join(timeout=2.0)
