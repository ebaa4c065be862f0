"""The RoTip tip motors: Dynamixel servos on one Protocol 2.0 bus, with dynamixel-sdk.

The paper does not name the motor, so its control table is a :class:`MotorModel`
(default: the X series, e.g. XM430-W350). The active tip turns in velocity mode; ``hold()``
switches to extended-position mode at the present angle (the passive tip's mode, and the
active tip's after feeding). Settings (operating mode, limits) live in the servo's EEPROM
area, which it refuses to write while the torque is on: each switch turns the torque off,
writes, and turns it on again. Every read checks the hardware-error status and the
temperature; a timed-out read is retried.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from rotipbot.exceptions import InvalidInputError, RotipbotError
from rotipbot.hardware.interfaces import TipMotor, TipMotorState


class MotorError(RotipbotError):
    """A tip motor cannot be reached, reports a hardware error or runs too hot."""


HARDWARE_ERRORS = {
    0: "input voltage",
    2: "overheating",
    3: "motor encoder",
    4: "electrical shock",
    5: "overload",
}


@dataclass(frozen=True)
class MotorModel:
    """Addresses and units of a Dynamixel control table (X series by default)."""

    name: str = "XM430-W350"
    operating_mode: int = 11
    current_limit: int = 38
    velocity_limit: int = 44
    torque_enable: int = 64
    hardware_error: int = 70
    goal_velocity: int = 104
    goal_position: int = 116
    present_current: int = 126  # 2 bytes, then velocity (4) and position (4): one read
    present_position: int = 132
    present_temperature: int = 146
    rpm_per_unit: float = 0.229
    counts_per_rev: int = 4096
    amps_per_unit: float = 0.00269
    torque_per_amp: float = 1.8  # N m / A, for the torque estimate
    velocity_mode: int = 1
    extended_position_mode: int = 4


@dataclass(frozen=True)
class DynamixelConfig:
    port: str  # /dev/serial/by-id/usb-ROBOTIS_... (a U2D2)
    ids: dict[str, int] = field(default_factory=lambda: {"active": 1, "passive": 2})
    baudrate: int = 57600
    model: MotorModel = field(default_factory=MotorModel)
    max_velocity_rad_s: float = 6.0
    current_limit_a: float = 1.0
    max_temperature_c: float = 70.0
    retries: int = 3

    def __post_init__(self) -> None:
        if not self.port:
            raise InvalidInputError("the tip motors need a serial port")
        if (
            not self.ids
            or len(set(self.ids.values())) != len(self.ids)
            or any(not 0 <= i <= 252 for i in self.ids.values())
        ):
            raise InvalidInputError(f"motor ids must be distinct, 0..252, got {self.ids}")
        if (
            not 0 < self.max_velocity_rad_s <= 50
            or not 0 < self.current_limit_a <= 10
            or not 20 <= self.max_temperature_c <= 90
        ):
            raise InvalidInputError(
                "velocity, current and temperature limits must be positive and within the servo's range"
            )


class DynamixelBus:
    """One serial bus shared by the motors on it; opened by the first, closed by the last."""

    def __init__(self, config: DynamixelConfig) -> None:
        self.config = config
        self.lock = threading.Lock()
        self.users = 0
        self.port: Any = None
        self.packets: Any = None

    def open(self) -> None:
        with self.lock:
            if self.users == 0:
                try:
                    from dynamixel_sdk import PacketHandler, PortHandler
                except ImportError as exc:  # pragma: no cover
                    raise MotorError(
                        "the tip motors need dynamixel-sdk: pip install 'rotipbot[hardware]'"
                    ) from exc
                port = PortHandler(self.config.port)
                try:
                    ok = port.openPort() and port.setBaudRate(self.config.baudrate)
                except OSError as exc:  # pyserial's SerialException
                    ok, why = False, f": {exc}"
                else:
                    why = ""
                if not ok:
                    raise MotorError(
                        f"cannot open the motor bus on {self.config.port} at {self.config.baudrate} baud{why} (see docs/hardware.md)"
                    )
                self.port, self.packets = port, PacketHandler(2.0)
            self.users += 1

    def close(self) -> None:
        with self.lock:
            self.users = max(0, self.users - 1)
            if self.users == 0 and self.port is not None:
                self.port.closePort()
                self.port = None

    def _check(self, motor_id: int, what: str, result: int, error: int) -> None:
        if result != 0:
            raise MotorError(f"motor {motor_id}: {what} failed: {self.packets.getTxRxResult(result)}")
        if error & 0x7F:
            raise MotorError(f"motor {motor_id}: {what} refused: {self.packets.getRxPacketError(error)}")

    def read(self, motor_id: int, address: int, length: int) -> bytes:
        last = ""
        for _ in range(self.config.retries):
            with self.lock:
                data, result, error = self.packets.readTxRx(self.port, motor_id, address, length)
            if result == 0 and not error & 0x7F:
                return bytes(data)
            last = self.packets.getTxRxResult(result) if result != 0 else self.packets.getRxPacketError(error)
        raise MotorError(
            f"motor {motor_id}: reading {length} bytes at {address} failed {self.config.retries} times: {last}"
        )

    def write(self, motor_id: int, address: int, value: int, length: int) -> None:
        """A register write, repeated when its status packet is lost (writing a register twice
        is harmless); a refusal by the servo is not repeated."""
        data = list(int(value).to_bytes(length, "little", signed=value < 0))
        for _ in range(self.config.retries):
            with self.lock:
                result, error = self.packets.writeTxRx(self.port, motor_id, address, length, data)
            if result == 0:
                break
        self._check(motor_id, f"writing {value} at {address}", result, error)


class DynamixelTipMotor(TipMotor):
    def __init__(self, bus: DynamixelBus, role: str) -> None:
        if role not in bus.config.ids:
            raise InvalidInputError(f"no motor id for the {role!r} tip in {bus.config.ids}")
        self.bus, self.role, self.id = bus, role, bus.config.ids[role]
        self.m = bus.config.model
        self._connected = False
        self.mode: int | None = None

    @property
    def is_connected(self) -> bool:
        return self._connected

    def _set_mode(self, mode: int, goal_address: int, goal: Callable[[], int]) -> None:
        """Torque off, write the mode (an EEPROM setting) and a goal taken with the torque off,
        torque on: the servo never acts on a goal left over from the other mode."""
        if self.mode == mode:
            return
        self.bus.write(self.id, self.m.torque_enable, 0, 1)
        self.bus.write(self.id, self.m.operating_mode, mode, 1)
        self.bus.write(self.id, goal_address, goal(), 4)
        self.bus.write(self.id, self.m.torque_enable, 1, 1)
        self.mode = mode

    def _present_counts(self) -> int:
        return int.from_bytes(self.bus.read(self.id, self.m.present_position, 4), "little", signed=True)

    def connect(self) -> None:
        if self._connected:
            return
        self.bus.open()
        try:
            c, m = self.bus.config, self.m
            self.bus.write(self.id, m.torque_enable, 0, 1)
            self.bus.write(self.id, m.velocity_limit, self._velocity_units(c.max_velocity_rad_s), 4)
            self.bus.write(self.id, m.current_limit, int(c.current_limit_a / m.amps_per_unit), 2)
            self.mode = None
            self._connected = True
            self.hold()
        except Exception:
            self._connected = False
            self.bus.close()
            raise

    def _velocity_units(self, rad_s: float) -> int:
        return int(round(abs(rad_s) * 60.0 / (2 * math.pi) / self.m.rpm_per_unit))

    def read(self) -> TipMotorState:
        self._require_connected()
        m = self.m
        raw = self.bus.read(self.id, m.present_current, 10)
        current = int.from_bytes(raw[0:2], "little", signed=True) * m.amps_per_unit
        velocity = int.from_bytes(raw[2:6], "little", signed=True) * m.rpm_per_unit * 2 * math.pi / 60.0
        angle = int.from_bytes(raw[6:10], "little", signed=True) * 2 * math.pi / m.counts_per_rev
        err = self.bus.read(self.id, m.hardware_error, 1)[0]
        if err:
            names = [n for bit, n in HARDWARE_ERRORS.items() if err & (1 << bit)]
            raise MotorError(
                f"{self.role} tip motor {self.id}: hardware error {', '.join(names) or hex(err)} (reboot it after clearing the cause)"
            )
        temp = self.bus.read(self.id, m.present_temperature, 1)[0]
        if temp > self.bus.config.max_temperature_c:
            raise MotorError(
                f"{self.role} tip motor {self.id} at {temp} C, above the {self.bus.config.max_temperature_c} C limit"
            )
        return TipMotorState(angle=angle, velocity=velocity, torque=current * m.torque_per_amp)

    def send_velocity(self, velocity: float) -> None:
        self._require_connected()
        if not math.isfinite(velocity):
            raise InvalidInputError(f"tip velocity must be finite, got {velocity}")
        limit = self.bus.config.max_velocity_rad_s
        v = max(-limit, min(limit, velocity))
        self._set_mode(self.m.velocity_mode, self.m.goal_velocity, lambda: 0)
        self.bus.write(self.id, self.m.goal_velocity, int(math.copysign(self._velocity_units(v), v)), 4)

    def hold(self) -> None:
        self._require_connected()
        if self.mode == self.m.extended_position_mode:
            self.bus.write(self.id, self.m.goal_position, self._present_counts(), 4)
        else:  # the goal is where the shaft stopped once the torque went off
            self._set_mode(self.m.extended_position_mode, self.m.goal_position, self._present_counts)

    def disconnect(self) -> None:
        """Hold where it is (a turning tip must not keep turning), then release the bus."""
        if not self._connected:
            return
        try:
            self.hold()
        finally:
            self._connected = False
            self.bus.close()
