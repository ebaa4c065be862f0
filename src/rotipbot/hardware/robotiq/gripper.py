"""The Robotiq 2F-85 over Modbus RTU (its USB-RS485 adapter) or Modbus TCP (through the UR's
tool communication), with pymodbus.

A poller thread reads the status registers at ``poll_hz``: the gripper faults (0x09) after
1 s without communication, and the episode must see a stale or faulted gripper at once.
A read after a command waits for a status requested after it, so that a poll delayed on a
loaded computer never reports the fingers where they were before the command.
Every position command carries the grip-force cap of the config.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from rotipbot.exceptions import InvalidInputError, RotipbotError
from rotipbot.hardware.interfaces import Gripper, GripperState
from rotipbot.hardware.robotiq.registers import (
    COMMAND_ADDRESS,
    DEVICE_ID,
    STATUS_ADDRESS,
    Calibration,
    Command,
    Status,
)


class GripperError(RotipbotError):
    """The gripper cannot be reached, did not activate, reports a fault or went silent."""


@dataclass(frozen=True)
class RobotiqConfig:
    port: str | None = None  # serial device for Modbus RTU, e.g. /dev/serial/by-id/usb-FTDI_...
    host: str | None = None  # or a Modbus TCP server (the UR's tool communication)
    tcp_port: int = 502
    device_id: int = DEVICE_ID
    baudrate: int = 115200
    timeout_s: float = 0.2
    poll_hz: float = 50.0
    activation_timeout_s: float = 5.0
    stale_after_s: float = 0.5
    max_force_n: float = 60.0  # cap on every command: thin sheets need little
    speed_mm_s: float = 50.0
    calibration: Calibration = field(default_factory=Calibration)

    def __post_init__(self) -> None:
        if (self.port is None) == (self.host is None):
            raise InvalidInputError(
                "give exactly one of port (Modbus RTU) or host (Modbus TCP) for the gripper"
            )
        if not 0 <= self.device_id <= 247:
            raise InvalidInputError(f"Modbus device id must be 0..247, got {self.device_id}")
        if not 2.0 <= self.poll_hz <= 500.0:
            raise InvalidInputError(
                f"poll_hz must be 2..500 (the gripper faults after 1 s of silence), got {self.poll_hz}"
            )
        lo, hi = self.calibration.force_n
        if not lo <= self.max_force_n <= hi:
            raise InvalidInputError(
                f"max_force_n must be within the 2F-85's {lo}..{hi} N, got {self.max_force_n}"
            )
        if (
            not 0 < self.timeout_s <= 5
            or not 0 < self.stale_after_s <= 5
            or not 0 < self.activation_timeout_s <= 60
        ):
            raise InvalidInputError("gripper timeouts must be positive and at most a few seconds")


class RobotiqGripper(Gripper):
    def __init__(self, config: RobotiqConfig, client: Any = None) -> None:
        self.config = config
        self._client = client
        self._io = threading.Lock()
        self._fresh = threading.Condition()
        self._sent = 0.0  # when the last command was written (monotonic, inside the bus lock)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._status: Status | None = None
        self._stamp = 0.0  # when the newest status was requested
        self._error: str | None = None
        self._force = (
            0.0  # the cap of the last command: the 2F-85 reports no force, only that it stopped on an object
        )
        self.polls = 0

    def _make_client(self) -> Any:
        try:
            from pymodbus.client import ModbusSerialClient, ModbusTcpClient
        except ImportError as exc:  # pragma: no cover
            raise GripperError("the Robotiq driver needs pymodbus: pip install 'rotipbot[hardware]'") from exc
        c = self.config
        if c.port is not None:
            return ModbusSerialClient(
                c.port,
                baudrate=c.baudrate,
                bytesize=8,
                parity="N",
                stopbits=1,
                timeout=c.timeout_s,
                retries=1,
            )
        assert c.host is not None  # the config names a serial port or a host
        return ModbusTcpClient(c.host, port=c.tcp_port, timeout=c.timeout_s, retries=1)

    @property
    def is_connected(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _where(self) -> str:
        c = self.config
        return c.port if c.port is not None else f"{c.host}:{c.tcp_port}"

    def _write(self, cmd: Command) -> None:
        with self._io:
            r = self._client.write_registers(
                COMMAND_ADDRESS, cmd.registers(), device_id=self.config.device_id
            )
            self._sent = time.monotonic()
        if r.isError():
            raise GripperError(f"gripper at {self._where()} refused a command: {r}")

    def _read_status(self) -> tuple[Status, float]:
        """The status and when it was requested."""
        with self._io:
            t = time.monotonic()
            r = self._client.read_input_registers(STATUS_ADDRESS, count=3, device_id=self.config.device_id)
        if r.isError():
            raise GripperError(f"gripper at {self._where()} did not answer a status read: {r}")
        return Status.from_registers(list(r.registers)), t

    def connect(self) -> None:
        if self.is_connected:
            return
        c = self.config
        self._client = self._client or self._make_client()
        if not self._client.connect():
            raise GripperError(
                f"cannot reach the gripper at {self._where()} (wiring, port permissions, or the UR's tool communication; see docs/hardware.md)"
            )
        try:
            self._write(Command(activate=False, go=False))  # reset clears a fault such as 0x09
            self._write(Command(activate=True, go=False))
            t_end = time.monotonic() + c.activation_timeout_s
            while not (s := self._read_status()[0]).ready:
                if time.monotonic() > t_end:
                    raise GripperError(
                        f"gripper at {self._where()} did not activate in {c.activation_timeout_s} s (status {s.activation}, {s.fault_text})"
                    )
                time.sleep(0.02)
        except Exception as exc:
            self._client.close()
            if isinstance(exc, GripperError):
                raise
            raise GripperError(f"gripper at {self._where()}: {exc}") from exc
        self._status, self._stamp, self._error = s, time.monotonic(), None
        self._stop.clear()
        self._thread = threading.Thread(target=self._poll, name="robotiq-poll", daemon=True)
        self._thread.start()

    def _poll(self) -> None:
        period = 1.0 / self.config.poll_hz
        while not self._stop.wait(period):
            try:
                s, t = self._read_status()
            except Exception as exc:  # noqa: BLE001 - any transport failure is a stale gripper
                self._error = str(exc)
                continue
            with self._fresh:
                self._status, self._stamp, self._error = s, t, None
                self.polls += 1
                self._fresh.notify_all()

    def status(self) -> Status:
        """The newest status; an error when it is stale or reports a fault."""
        if self._thread is None:
            self._require_connected()
        age = time.monotonic() - self._stamp
        if self._status is None or age > self.config.stale_after_s:
            raise GripperError(
                f"gripper at {self._where()} silent for {age:.2f} s"
                + (f" ({self._error})" if self._error else "")
            )
        if self._status.fault != 0:
            raise GripperError(f"gripper fault 0x{self._status.fault:02X}: {self._status.fault_text}")
        return self._status

    def read(self) -> GripperState:
        if self._thread is not None:
            with self._fresh:
                self._fresh.wait_for(lambda: self._stamp > self._sent, timeout=self.config.stale_after_s)
        s = self.status()
        holding = s.object in (1, 2)
        return GripperState(
            width=self.config.calibration.width(s.position), force=self._force if holding else 0.0
        )

    def send(self, width: float, force_limit: float | None = None) -> None:
        self.status()
        if not math.isfinite(width) or width < 0:
            raise InvalidInputError(f"gripper width must be a non-negative number of metres, got {width}")
        force = min(
            self.config.max_force_n, force_limit if force_limit is not None else self.config.max_force_n
        )
        cal = self.config.calibration
        self._write(
            Command(
                True, True, cal.count(width), cal.speed_byte(self.config.speed_mm_s), cal.force_byte(force)
            )
        )
        self._force = max(force, cal.force_n[0])

    def disconnect(self) -> None:
        """Stop polling and close the port; the gripper keeps what it holds."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._thread = None
        if self._client is not None:
            self._client.close()
