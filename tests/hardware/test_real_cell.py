"""Tests that need the real cell: run with ``pytest -m hardware`` and ``ROTIPBOT_CELL`` set to
the lab's cell file. They only read and release each device; nothing moves."""

import os
from pathlib import Path

import pytest

pytestmark = pytest.mark.hardware


@pytest.fixture
def cell_file() -> Path:
    path = os.environ.get("ROTIPBOT_CELL")
    if not path:
        pytest.skip("set ROTIPBOT_CELL to the cell file of a real cell")
    return Path(path)


def test_every_device_of_the_real_cell_answers(cell_file):
    from rotipbot.hardware.cell import check_cell, load_cell

    rows = check_cell(load_cell(cell_file))
    assert rows and all(r["status"] == "ok" for r in rows), rows


def test_the_tip_cameras_give_frames_that_look_like_a_free_tip(cell_file):
    """With both tips free, each camera's frame is close to the reference it captured at connect
    (the perception's plausibility check passes and nothing is segmented as contact)."""
    import time

    from rotipbot.hardware.cell import build_devices, load_cell
    from rotipbot.perception.pipeline import LearnedPerception, plausibility

    devices = build_devices(load_cell(cell_file)).devices
    cameras = [devices[f"tactile.{finger}"] for finger in ("active", "passive")]
    perception = LearnedPerception()
    try:
        for camera in cameras:
            camera.connect()
            deadline = time.monotonic() + 2.0
            frame = camera.read()
            while frame is None and time.monotonic() < deadline:
                time.sleep(0.05)
                frame = camera.read()
            assert frame is not None and frame.reference is not None
            contact = perception.contact(frame)
            assert plausibility(frame.image, frame.reference, contact) is None
            assert contact.mean() < 0.01
    finally:
        for camera in cameras:
            camera.disconnect()
