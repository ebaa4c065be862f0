import time

import pytest

pytest.importorskip("pymodbus")

from fakes.robotiq import FakeRobotiqServer, GripperModel  # noqa: E402

from rotipbot.exceptions import InvalidInputError  # noqa: E402
from rotipbot.hardware.robotiq import (
    Calibration,
    Command,
    GripperError,
    RobotiqConfig,
    RobotiqGripper,
    Status,
)  # noqa: E402


def test_register_codec_matches_the_manuals_examples_and_round_trips():
    # manual, "close with full speed and force": 09 00 00 FF FF FF
    assert Command(True, True, 255, 255, 255).registers() == [0x0900, 0x00FF, 0xFFFF]
    assert Command(False, False).registers()[0] == 0  # reset
    for cmd in (Command(True, False, 0, 0, 0), Command(True, True, 17, 200, 3, automatic_release=True)):
        assert Command.from_registers(cmd.registers()) == cmd
    s = Status(True, True, 3, 2, 0x09, 230, 151, 120.0)
    assert Status.from_registers(s.registers()) == s and s.ready and not s.moving
    assert Status.from_registers([0xF900, 0x00E6, 0x9712]).object == 3  # gOBJ in the top bits
    with pytest.raises(InvalidInputError, match="position"):
        Command(position=256).registers()


def test_width_calibration_is_monotonic_and_clamped():
    cal = Calibration(open_count=3, closed_count=230, stroke_m=0.085, axis_offset_m=0.012)
    assert cal.width(3) == pytest.approx(0.097) and cal.width(230) == pytest.approx(0.012)
    assert cal.count(cal.width(100)) == 100 and cal.count(1.0) == 3 and cal.count(0.0) == 230
    assert cal.force_byte(20.0) == 0 and cal.force_byte(235.0) == 255 and cal.force_byte(1e6) == 255
    with pytest.raises(InvalidInputError):
        Calibration(open_count=200, closed_count=100)


@pytest.mark.parametrize("serial", [False, True], ids=["modbus-tcp", "modbus-rtu"])
def test_activates_closes_on_an_object_and_caps_the_force(serial):
    model = GripperModel(object_at=150)
    with FakeRobotiqServer(model, serial=serial) as srv:
        where = {"port": srv.port} if serial else {"host": "127.0.0.1", "tcp_port": srv.port}
        g = RobotiqGripper(RobotiqConfig(**where, max_force_n=40.0))
        g.connect()
        try:
            assert g.read().width == pytest.approx(0.085, abs=1e-3) and g.status().ready
            g.send(0.0, force_limit=100.0)  # more than the cap asks for
            t_end = time.monotonic() + 5
            while g.status().object != 2 and time.monotonic() < t_end:
                time.sleep(0.02)
            s = g.status()
            assert s.object == 2 and s.position == 150  # stopped on the object, not at the request
            assert model.commands[-1].force == Calibration().force_byte(40.0)
            assert g.read().force == pytest.approx(40.0) and g.read().width == pytest.approx(
                Calibration().width(150)
            )
            assert g.polls > 5  # the poller keeps the gripper from faulting on silence
            model.fault = 0x0E
            time.sleep(0.1)
            with pytest.raises(GripperError, match="0x0E: overcurrent"):
                g.read()
        finally:
            g.disconnect()
    # the server is gone: nothing answers
    with pytest.raises(GripperError, match="cannot reach|did not answer"):
        RobotiqGripper(RobotiqConfig(**where, timeout_s=0.1)).connect()


def test_a_read_after_a_command_reports_a_status_requested_after_it():
    """Polled at 2 Hz, the newest status is up to 0.5 s old: a read right after a command
    waits for the next poll instead of reporting the fingers before it."""
    with FakeRobotiqServer(GripperModel()) as srv:
        g = RobotiqGripper(RobotiqConfig(host="127.0.0.1", tcp_port=srv.port, poll_hz=2.0, stale_after_s=2.0))
        g.connect()
        try:
            for width in (0.05, 0.03):
                g.send(width)
                t0 = time.monotonic()
                g.read()
                assert g.status().position_request == Calibration().count(width)
            assert time.monotonic() - t0 < 1.0  # no longer than one poll period and a bit
        finally:
            g.disconnect()


def test_a_pulled_cable_makes_the_gripper_stale():
    with FakeRobotiqServer(GripperModel()) as srv:
        g = RobotiqGripper(
            RobotiqConfig(host="127.0.0.1", tcp_port=srv.port, stale_after_s=0.3, timeout_s=0.1)
        )
        g.connect()
    try:
        time.sleep(0.6)  # the server is gone: polls fail
        with pytest.raises(GripperError, match="silent"):
            g.read()
        with pytest.raises(GripperError, match="silent"):
            g.send(0.02)
    finally:
        g.disconnect()


def test_reactivation_clears_the_silence_fault():
    model = GripperModel()
    with FakeRobotiqServer(model) as srv:
        cfg = RobotiqConfig(host="127.0.0.1", tcp_port=srv.port)
        g = RobotiqGripper(cfg)
        g.connect()
        g.disconnect()
        time.sleep(1.1)
        model.step()
        assert model.fault == 0x09  # 1 s without a request
        g = RobotiqGripper(cfg)
        g.connect()  # reset + activate clears it
        assert g.status().fault == 0
        g.disconnect()


def test_bad_configs_are_named():
    with pytest.raises(InvalidInputError, match="exactly one"):
        RobotiqConfig()
    with pytest.raises(InvalidInputError, match="max_force_n"):
        RobotiqConfig(port="/dev/ttyUSB0", max_force_n=500.0)
