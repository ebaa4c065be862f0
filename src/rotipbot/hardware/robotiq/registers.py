"""The Robotiq 2F-85's Modbus register map as pure functions (Robotiq 2F-85/140 manual, sec. 4).

Commands go to holding registers 1000-1002, six bytes, big-endian in each register:
action request (rACT bit 0, rGTO bit 3, rATR bit 4, rARD bit 5), two reserved bytes,
position request rPR (0 open ... 255 closed), speed rSP and force rFR (0-255 each).
Status comes from input registers 2000-2002: gripper status (gACT bit 0, gGTO bit 3,
gSTA bits 4-5, gOBJ bits 6-7), a reserved byte, fault status (gFLT low nibble, kFLT high),
the echoed position request gPR, the position gPO and the motor current gCU (x 10 mA).
"""

from __future__ import annotations

from dataclasses import dataclass

from rotipbot.exceptions import InvalidInputError

COMMAND_ADDRESS = 1000
STATUS_ADDRESS = 2000
DEVICE_ID = 9

OBJECT = {0: "moving", 1: "contact while opening", 2: "contact while closing", 3: "at position"}
FAULTS = {
    0x00: "no fault",
    0x05: "action delayed: activation must complete first",
    0x07: "the activation bit must be set before any action",
    0x08: "maximum operating temperature exceeded",
    0x09: "no communication for at least 1 s",
    0x0A: "under minimum operating voltage",
    0x0B: "automatic release in progress",
    0x0C: "internal fault",
    0x0D: "activation fault: check for interference",
    0x0E: "overcurrent",
    0x0F: "automatic release completed",
}


def _byte(name: str, v: int) -> int:
    if not isinstance(v, int) or not 0 <= v <= 255:
        raise InvalidInputError(f"{name} must be an integer 0..255, got {v!r}")
    return v


@dataclass(frozen=True)
class Command:
    activate: bool = True
    go: bool = True
    position: int = 0  # 0 open .. 255 closed
    speed: int = 255
    force: int = 0
    automatic_release: bool = False

    def registers(self) -> list[int]:
        action = (1 if self.activate else 0) | (8 if self.go else 0) | (16 if self.automatic_release else 0)
        pos, speed, force = (
            _byte("position", self.position),
            _byte("speed", self.speed),
            _byte("force", self.force),
        )
        return [action << 8, pos, (speed << 8) | force]

    @staticmethod
    def from_registers(regs: list[int]) -> Command:
        if len(regs) != 3 or any(not 0 <= r <= 0xFFFF for r in regs):
            raise InvalidInputError(f"a command is 3 registers of 16 bits, got {regs!r}")
        action = regs[0] >> 8
        return Command(
            bool(action & 1),
            bool(action & 8),
            regs[1] & 0xFF,
            regs[2] >> 8,
            regs[2] & 0xFF,
            bool(action & 16),
        )


@dataclass(frozen=True)
class Status:
    activated: bool  # gACT
    going: bool  # gGTO
    activation: int  # gSTA: 0 reset, 1 activating, 3 done
    object: int  # gOBJ, see OBJECT
    fault: int  # gFLT
    position_request: int  # gPR
    position: int  # gPO
    current_ma: float  # gCU x 10 mA

    @property
    def ready(self) -> bool:
        return self.activated and self.activation == 3

    @property
    def moving(self) -> bool:
        return self.going and self.object == 0

    @property
    def fault_text(self) -> str:
        return FAULTS.get(self.fault, f"fault 0x{self.fault:02X}")

    def registers(self) -> list[int]:
        status = (
            (1 if self.activated else 0)
            | (8 if self.going else 0)
            | ((self.activation & 3) << 4)
            | ((self.object & 3) << 6)
        )
        cu = _byte("current", int(round(self.current_ma / 10.0)))
        return [
            status << 8,
            ((self.fault & 0x0F) << 8) | _byte("position request", self.position_request),
            (_byte("position", self.position) << 8) | cu,
        ]

    @staticmethod
    def from_registers(regs: list[int]) -> Status:
        if len(regs) != 3 or any(not 0 <= r <= 0xFFFF for r in regs):
            raise InvalidInputError(f"a status is 3 registers of 16 bits, got {regs!r}")
        s = regs[0] >> 8
        return Status(
            bool(s & 1),
            bool(s & 8),
            (s >> 4) & 3,
            (s >> 6) & 3,
            (regs[1] >> 8) & 0x0F,
            regs[1] & 0xFF,
            regs[2] >> 8,
            10.0 * (regs[2] & 0xFF),
        )


@dataclass(frozen=True)
class Calibration:
    """Width <-> position count, and the 2F-85's speed and force ranges (manual, sec. 6)."""

    open_count: int = 3  # position reported fully open
    closed_count: int = 230  # position reported closed on nothing
    stroke_m: float = 0.085
    axis_offset_m: float = 0.0  # the fingertips' axes lie this much further apart than the jaws
    speed_mm_s: tuple[float, float] = (20.0, 150.0)
    force_n: tuple[float, float] = (20.0, 235.0)

    def __post_init__(self) -> None:
        if not 0 <= self.open_count < self.closed_count <= 255:
            raise InvalidInputError(
                f"need 0 <= open_count < closed_count <= 255, got {self.open_count}, {self.closed_count}"
            )
        if not 0.01 <= self.stroke_m <= 0.3:
            raise InvalidInputError(f"stroke_m must be 0.01..0.3 m, got {self.stroke_m}")

    def width(self, count: int) -> float:
        """Distance between the tips' axes at a position count (m)."""
        share = (self.closed_count - min(max(count, self.open_count), self.closed_count)) / (
            self.closed_count - self.open_count
        )
        return share * self.stroke_m + self.axis_offset_m

    def count(self, width: float) -> int:
        """The position request for a width, clamped to the stroke."""
        share = (width - self.axis_offset_m) / self.stroke_m
        share = min(max(share, 0.0), 1.0)
        return int(round(self.closed_count - share * (self.closed_count - self.open_count)))

    def force_byte(self, newton: float) -> int:
        lo, hi = self.force_n
        return int(round(255 * min(max((newton - lo) / (hi - lo), 0.0), 1.0)))

    def speed_byte(self, mm_s: float) -> int:
        lo, hi = self.speed_mm_s
        return int(round(255 * min(max((mm_s - lo) / (hi - lo), 0.0), 1.0)))
