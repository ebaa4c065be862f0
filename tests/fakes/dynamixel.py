"""Dynamixel X-series servos speaking Protocol 2.0 on a pseudo-terminal: header, CRC-16,
byte stuffing, ping / read / write / reboot; velocity and extended-position modes that move
the shaft with time; EEPROM writes refused while the torque is on, as the servo does."""

from __future__ import annotations

import os
import threading
import time

HEADER = bytes([0xFF, 0xFF, 0xFD, 0x00])
EEPROM_END = 64


def crc16(data: bytes) -> int:
    crc = 0
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    return body.replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")


def unstuff(body: bytes) -> bytes:
    return body.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


class Servo:
    def __init__(self) -> None:
        self.table = bytearray(256)
        self.table[11] = 3  # position mode from the factory
        self.table[146] = 35  # degrees C
        self.position = 1000.0  # counts
        self.t = time.monotonic()

    def get(self, addr: int, n: int, signed: bool = True) -> int:
        return int.from_bytes(self.table[addr : addr + n], "little", signed=signed)

    def step(self) -> None:
        now = time.monotonic()
        dt, self.t = now - self.t, now
        torque, mode, k = self.table[64], self.table[11], 0.229 * 4096 / 60.0  # counts/s per velocity unit
        vel_units = 0
        if torque and mode == 1:
            vel_units = self.get(104, 4)
            self.position += vel_units * k * dt
        elif torque and mode == 4 and dt > 0:
            cps = max(1, self.get(44, 4)) * k
            step = max(-cps * dt, min(cps * dt, self.get(116, 4) - self.position))
            self.position += step
            vel_units = int(step / dt / k)
        self.table[128:132] = int(vel_units).to_bytes(4, "little", signed=True)
        self.table[132:136] = int(round(self.position)).to_bytes(4, "little", signed=True)
        self.table[126:128] = (120 if torque else 0).to_bytes(2, "little", signed=True)


class FakeDynamixelBus:
    def __init__(self, ids: tuple[int, ...] = (1, 2)) -> None:
        self.servos = {i: Servo() for i in ids}
        self.master, slave = os.openpty()
        self.path = os.ttyname(slave)
        self._slave = slave
        self.drop_next = 0  # answers to swallow (a timed-out read)
        self.bad_crc = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)

    def __enter__(self) -> FakeDynamixelBus:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        os.close(self.master)
        os.close(self._slave)

    def _serve(self) -> None:
        buf = b""
        os.set_blocking(self.master, False)
        while not self._stop.is_set():
            try:
                buf += os.read(self.master, 4096)
            except BlockingIOError:
                time.sleep(0.0005)
                continue
            while True:
                k = buf.find(HEADER)
                if k < 0 or len(buf) < k + 7:
                    break
                n = int.from_bytes(buf[k + 5 : k + 7], "little")
                if len(buf) < k + 7 + n:
                    break
                packet, buf = buf[k : k + 7 + n], buf[k + 7 + n :]
                self._handle(packet)

    def _reply(self, dxl_id: int, error: int, params: bytes = b"") -> None:
        if self.drop_next:
            self.drop_next -= 1
            return
        body = stuff(bytes([0x55, error]) + params)
        pkt = HEADER + bytes([dxl_id]) + (len(body) + 2).to_bytes(2, "little") + body
        os.write(self.master, pkt + crc16(pkt).to_bytes(2, "little"))

    def _handle(self, packet: bytes) -> None:
        if crc16(packet[:-2]) != int.from_bytes(packet[-2:], "little"):
            self.bad_crc += 1
            return
        dxl_id, inst, params = packet[4], packet[7], unstuff(packet[8:-2])
        servo = self.servos.get(dxl_id)
        if servo is None:
            return  # nobody answers for an absent id
        servo.step()
        if inst == 0x01:  # ping: model number 1020 (XM430-W350), firmware 48
            self._reply(dxl_id, 0, (1020).to_bytes(2, "little") + bytes([48]))
        elif inst == 0x02:
            addr, n = int.from_bytes(params[0:2], "little"), int.from_bytes(params[2:4], "little")
            self._reply(dxl_id, 0, bytes(servo.table[addr : addr + n]))
        elif inst == 0x03:
            addr, data = int.from_bytes(params[0:2], "little"), params[2:]
            if addr < EEPROM_END and servo.table[64]:
                self._reply(dxl_id, 0x07)  # access error: EEPROM while torque is on
                return
            servo.table[addr : addr + len(data)] = data
            self._reply(dxl_id, 0)
        elif inst == 0x08:
            servo.table[70] = 0
            servo.table[64] = 0
            self._reply(dxl_id, 0)
        else:
            self._reply(dxl_id, 0x02)  # instruction error
