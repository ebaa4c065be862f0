"""A Robotiq 2F-85 behind a real pymodbus server (TCP on the loopback, or RTU over two
pseudo-terminals wired back to back): activation takes a
moment, the fingers move at the commanded speed, stop on an object, and the gripper faults
(0x09) after 1 s without a request, as the real one does."""

from __future__ import annotations

import asyncio
import os
import select
import socket
import threading
import time
import tty

from pymodbus.server import ModbusSerialServer, ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

from rotipbot.hardware.robotiq.registers import (
    COMMAND_ADDRESS,
    DEVICE_ID,
    STATUS_ADDRESS,
    Command,
    Status,
)

COUNTS_PER_MM = 227 / 85.0


class GripperModel:
    def __init__(self, object_at: int | None = None, silence_fault_s: float = 1.0) -> None:
        self.cmd = Command(activate=False, go=False)
        self.activated_at: float | None = None
        self.position, self.obj, self.fault = 3.0, 3, 0
        self.object_at, self.silence_fault_s = object_at, silence_fault_s
        self.last, self.t = time.monotonic(), time.monotonic()
        self.commands: list[Command] = []

    def step(self) -> None:
        now = time.monotonic()
        dt, self.t = now - self.t, now
        if now - self.last > self.silence_fault_s and self.activated_at is not None:
            self.fault = 0x09
        self.last = now
        if not (
            self.cmd.activate
            and self.activated_at is not None
            and now - self.activated_at > 0.1
            and self.cmd.go
        ):
            return
        speed = (20 + 130 * self.cmd.speed / 255) * COUNTS_PER_MM
        target = float(self.cmd.position)
        if self.object_at is not None and target > self.object_at:
            target = float(self.object_at)
        step = max(-speed * dt, min(speed * dt, target - self.position))
        self.position += step
        if abs(self.position - target) < 1e-6:
            self.obj = 2 if target < self.cmd.position else 3
        else:
            self.obj = 0

    def status(self) -> Status:
        ready = self.activated_at is not None and time.monotonic() - self.activated_at > 0.1
        return Status(
            self.cmd.activate,
            self.cmd.go,
            3 if ready else (1 if self.cmd.activate else 0),
            self.obj,
            self.fault,
            self.cmd.position,
            int(round(self.position)),
            120.0 if self.obj == 2 else 10.0,
        )

    async def action(self, function_code, start_address, address, count, registers, set_values):
        self.step()
        if function_code == 16 and set_values is not None and address == COMMAND_ADDRESS:
            cmd = Command.from_registers(list(set_values))
            if cmd.activate and not self.cmd.activate:
                self.activated_at, self.fault = time.monotonic(), 0
            if not cmd.activate:
                self.activated_at = None
            self.cmd = cmd
            self.commands.append(cmd)
        if function_code == 4:
            regs = self.status().registers()
            for k in range(count):
                registers[address - start_address + k] = regs[address - STATUS_ADDRESS + k]
        return None


class NullModem:
    """Two pseudo-terminals wired back to back, as a USB-RS485 adapter and the gripper are:
    what one end writes, the other reads."""

    def __init__(self) -> None:
        self._fds = [os.openpty() for _ in range(2)]
        for _, slave in self._fds:
            tty.setraw(slave)
        self.ends = [os.ttyname(slave) for _, slave in self._fds]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._pump, daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        (a, _), (b, _) = self._fds
        while not self._stop.is_set():
            ready, _, _ = select.select([a, b], [], [], 0.05)
            for fd in ready:
                try:
                    data = os.read(fd, 4096)
                except OSError:
                    continue
                os.write(b if fd == a else a, data)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        for m, s in self._fds:
            os.close(m)
            os.close(s)


class FakeRobotiqServer:
    """The gripper model behind a pymodbus server: Modbus TCP on the loopback, or (with
    ``serial``) Modbus RTU at 115200 8N1 on one end of a :class:`NullModem`; ``self.port`` is
    then the other end's path, for the driver."""

    def __init__(self, model: GripperModel, serial: bool = False) -> None:
        self.model, self.serial = model, serial
        self.modem = NullModem() if serial else None
        if self.modem is not None:
            self.port = self.modem.ends[1]
        else:
            with socket.socket() as s:
                s.bind(("127.0.0.1", 0))
                self.port = s.getsockname()[1]
        blocks = (
            [SimData(0, 1, False, DataType.BITS)],
            [SimData(0, 1, False, DataType.BITS)],
            [SimData(COMMAND_ADDRESS, 3, 0, DataType.REGISTERS)],
            [SimData(STATUS_ADDRESS, 3, 0, DataType.REGISTERS)],
        )
        self.device = SimDevice(DEVICE_ID, simdata=blocks, action=model.action)
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._serve, daemon=True)

    def _serve(self) -> None:
        async def main() -> None:
            if self.modem is not None:
                self.server = ModbusSerialServer(self.device, port=self.modem.ends[0], baudrate=115200)
            else:
                self.server = ModbusTcpServer(self.device, address=("127.0.0.1", self.port))
            await self.server.serve_forever()

        asyncio.set_event_loop(self._loop)
        self._loop.run_until_complete(main())

    def __enter__(self) -> FakeRobotiqServer:
        self._thread.start()
        if self.modem is not None:
            time.sleep(0.3)  # the serial server opens its end
            return self
        t_end = time.monotonic() + 5
        while time.monotonic() < t_end:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", self.port)) == 0:
                    return self
            time.sleep(0.02)
        raise RuntimeError("fake gripper server did not start")

    def __exit__(self, *exc: object) -> None:
        asyncio.run_coroutine_threadsafe(self.server.shutdown(), self._loop).result(timeout=5)
        self._thread.join(timeout=5)
        if self.modem is not None:
            self.modem.close()
