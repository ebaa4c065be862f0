"""The D435 driver against recordings made with librealsense's own software device and
recorder: the same playback path a user's recording takes, no camera needed."""

import numpy as np
import pytest

from rotipbot.exceptions import InvalidInputError
from rotipbot.hardware.interfaces import DeviceNotConnectedError

rs = pytest.importorskip(
    "pyrealsense2", reason="needs pyrealsense2 and Debian's libusb-1.0-0", exc_type=ImportError
)

from rotipbot.hardware.realsense import (  # noqa: E402
    RealSenseCamera,
    RealSenseConfig,
    RealSenseError,
    write_recording,
)

K = np.array([[615.0, 0.0, 321.5], [0.0, 614.0, 238.25], [0.0, 0.0, 1.0]])


def frames(n):
    v, u = np.mgrid[0:480, 0:640]
    for k in range(n):
        rgb = np.stack([(u + 10 * k) % 256, v % 256, np.full_like(u, 40 * k)], -1).astype(np.uint8)
        depth = (0.2 + 0.01 * k + 1e-4 * u).astype(np.float32)  # a tilted plane, 1 cm further each frame
        depth[:20, :20] = 0.0  # no return
        yield rgb, depth


def test_a_recording_replays_in_order_with_aligned_depth_in_metres_and_its_intrinsics(tmp_path):
    """Each frame set comes back as recorded (the blue channel numbers them): colour exact,
    depth aligned to it in metres (millimetre steps; alignment leaves a few holes), the
    colour stream's intrinsics. librealsense's syncer may drop the first set while it
    pairs the streams; none later, and the order holds."""
    recorded = list(frames(5))
    path = write_recording(tmp_path / "d435.db3", recorded, K)
    cam = RealSenseCamera(RealSenseConfig(playback=str(path), real_time=False, timeout_ms=500))
    with pytest.raises(DeviceNotConnectedError):
        cam.read()
    got = []
    with cam:
        with pytest.raises(RealSenseError, match="no frame within 500 ms"):
            while True:  # until the recording has ended: named, not a hang
                got.append(cam.read())
    index = [int(f.rgb[0, 0, 2]) // 40 for f in got]
    assert index == list(range(5 - len(got), 5)) and len(got) >= 4
    for k, f in zip(index, got):
        rgb, depth = recorded[k]
        assert f.rgb.shape == (480, 640, 3) and f.rgb.dtype == np.uint8 and f.depth.dtype == np.float32
        np.testing.assert_array_equal(f.rgb, rgb)
        valid = f.depth > 0
        assert valid.mean() > 0.9 and not valid[:16, :16].any()  # the recorded hole stays a hole
        both = valid & (depth > 0)  # alignment smears a hole's rim
        np.testing.assert_allclose(f.depth[both], depth[both], atol=1.5e-3)
        np.testing.assert_allclose(f.K, K, atol=1e-4)
    assert not cam.is_connected


def test_bad_settings_and_recordings_are_named(tmp_path):
    with pytest.raises(InvalidInputError, match="640x480"):
        RealSenseConfig(width=320, height=240)
    with pytest.raises(InvalidInputError, match="6, 15, 30 or 60"):
        RealSenseConfig(fps=25)
    with pytest.raises(InvalidInputError, match="no RealSense recording"):
        RealSenseConfig(playback=str(tmp_path / "none.db3"))
    with pytest.raises(InvalidInputError, match=".db3"):
        write_recording(tmp_path / "x.bag", frames(1), K)
    with pytest.raises(InvalidInputError, match="depth"):
        write_recording(tmp_path / "x.db3", [(np.zeros((480, 640, 3), np.uint8), np.zeros((10, 10)))], K)
    junk = tmp_path / "junk.db3"
    junk.write_bytes(b"not a recording")
    with pytest.raises(RealSenseError, match="cannot start recording"):
        RealSenseCamera(RealSenseConfig(playback=str(junk))).connect()
