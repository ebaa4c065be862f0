import math
import time

import pytest

pytest.importorskip("dynamixel_sdk")

from fakes.dynamixel import FakeDynamixelBus  # noqa: E402

from rotipbot.exceptions import InvalidInputError  # noqa: E402
from rotipbot.hardware.dynamixel import (  # noqa: E402
    DynamixelBus,
    DynamixelConfig,
    DynamixelTipMotor,
    MotorError,
)


@pytest.fixture
def motors():
    with FakeDynamixelBus() as fake:
        bus = DynamixelBus(DynamixelConfig(port=fake.path, max_velocity_rad_s=6.0))
        tips = {r: DynamixelTipMotor(bus, r) for r in ("active", "passive")}
        for m in tips.values():
            m.connect()
        yield fake, bus, tips
        for m in tips.values():
            m.disconnect()


def test_one_bus_two_tips_velocity_then_hold(motors):
    fake, bus, tips = motors
    assert (
        bus.users == 2 and fake.servos[1].table[11] == 4 and fake.servos[2].table[11] == 4
    )  # both hold at connect
    assert fake.servos[1].get(44, 4) == round(
        6.0 * 60 / (2 * math.pi) / 0.229
    )  # the velocity limit went in (EEPROM, torque off)
    a = tips["active"]
    a.send_velocity(3.0)
    b0 = time.monotonic()
    s0 = a.read()
    a0 = time.monotonic()
    time.sleep(0.8)
    b1 = time.monotonic()
    s1 = a.read()
    a1 = time.monotonic()
    assert fake.servos[1].table[11] == 1 and s1.velocity == pytest.approx(3.0, abs=0.05)
    # the shaft turned at 3 rad/s between the two reads, whenever within them the servo sampled it
    assert 3.0 * (b1 - a0) - 0.01 <= s1.angle - s0.angle <= 3.0 * (a1 - b0) + 0.01
    a.hold()
    h = a.read().angle
    time.sleep(0.2)
    assert a.read().angle == pytest.approx(h, abs=0.01) and fake.servos[1].table[11] == 4
    tips["active"].send_velocity(100.0)  # clamped to the configured limit
    assert fake.servos[1].get(104, 4) == round(6.0 * 60 / (2 * math.pi) / 0.229)
    assert fake.bad_crc == 0


def test_stuffed_values_and_refused_eeprom_writes(motors):
    fake, bus, tips = motors
    # 0x00FDFFFF: little-endian FF FF FD 00, which the protocol must stuff and unstuff
    bus.write(1, 116, 0x00FDFFFF, 4)
    assert fake.servos[1].get(116, 4) == 0x00FDFFFF
    assert bus.read(1, 116, 4) == (0x00FDFFFF).to_bytes(4, "little")
    with pytest.raises(MotorError, match="refused"):
        bus.write(1, 11, 1, 1)  # operating mode while the torque is on


def test_a_lost_answer_is_retried_and_errors_are_named(motors):
    fake, bus, tips = motors
    fake.drop_next = 1
    assert math.isfinite(tips["passive"].read().angle)
    fake.drop_next = 1  # a write's status packet lost: written again
    bus.write(2, 116, 1234, 4)
    assert fake.servos[2].get(116, 4) == 1234
    fake.servos[2].table[70] = 1 << 5
    with pytest.raises(MotorError, match="overload"):
        tips["passive"].read()
    fake.servos[2].table[70] = 0
    fake.servos[1].table[146] = 80
    with pytest.raises(MotorError, match="80 C"):
        tips["active"].read()
    fake.servos[1].table[146] = 35
    with pytest.raises(InvalidInputError, match="finite"):
        tips["active"].send_velocity(float("nan"))


def test_a_missing_bus_or_motor_is_named(tmp_path):
    with pytest.raises(MotorError, match="cannot open the motor bus"):
        DynamixelTipMotor(DynamixelBus(DynamixelConfig(port=str(tmp_path / "ttyUSB9"))), "active").connect()
    with FakeDynamixelBus(ids=(1,)) as fake:
        with pytest.raises(MotorError, match="motor 2"):
            DynamixelTipMotor(DynamixelBus(DynamixelConfig(port=fake.path, retries=1)), "passive").connect()
    with pytest.raises(InvalidInputError, match="distinct"):
        DynamixelConfig(port="/dev/null", ids={"active": 1, "passive": 1})
