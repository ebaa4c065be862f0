import time

import cv2
import numpy as np
import pytest

from rotipbot.exceptions import InvalidInputError
from rotipbot.hardware.interfaces import DeviceNotConnectedError
from rotipbot.hardware.rotip import RoTipCamera, RoTipCameraConfig
from rotipbot.hardware.rotip.camera import CameraError
from rotipbot.tactile import TactileRenderer, load_optics, scenes


@pytest.fixture(scope="module")
def recording(tmp_path_factory, model):
    """A RoTip's stream as a video file: 12 frames of the free tip, then 30 of a press."""
    renderer, rng = TactileRenderer(model, load_optics()), np.random.default_rng(0)
    path = tmp_path_factory.mktemp("cam") / "rotip.avi"
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (640, 480))
    assert out.isOpened()
    press = renderer.render(
        scenes.press(model, [0.0, 0.2, -0.98], 0.0015, scenes.flat()).depth, rng=rng
    ).image
    free = renderer.reference(rng)
    for k in range(42):
        out.write((free if k < 12 else press)[:, :, ::-1].copy())
    out.release()
    return path, free, press


def pose():
    return 0.25, np.eye(4)


def test_camera_streams_frames_with_the_free_tip_as_reference(recording):
    path, free, press = recording
    cam = RoTipCamera(RoTipCameraConfig(str(path), reference_frames=8), pose)
    with pytest.raises(DeviceNotConnectedError):
        cam.read()
    cam.connect()
    try:
        assert np.abs(cam.reference.astype(int) - free).mean() < 3.0  # the free tip, through JPEG
        seen = []
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:
            f = cam.read()
            if f is not None and (not seen or f.timestamp > seen[-1].timestamp):
                seen.append(f)
            time.sleep(0.005)
        assert 20 <= len(seen) <= 34  # paced at 30 Hz: the file's 34 remaining frames, not a burst
        last = seen[-1]
        assert (
            last.image.shape == (480, 640, 3)
            and last.image.dtype == np.uint8
            and last.reference is cam.reference
        )
        assert np.abs(last.image.astype(int) - press).mean() < 3.0 and last.spin == 0.25
        assert np.all(np.diff([f.timestamp for f in seen]) > 0)
        # the recording has ended: read() keeps returning the newest frame, which goes stale
        assert cam.read() is last and time.monotonic() - last.timestamp > 0.3
    finally:
        cam.disconnect()
    assert not cam.is_connected


def test_a_missing_camera_or_a_wrong_size_is_named(recording, tmp_path):
    with pytest.raises(CameraError, match="cannot open"):
        RoTipCamera(RoTipCameraConfig(str(tmp_path / "none.avi"), open_timeout_s=0.2), pose).connect()
    with pytest.raises(CameraError, match="640x480 frames, configured 320x240"):
        RoTipCamera(RoTipCameraConfig(str(recording[0]), width=320, height=240), pose).connect()
    with pytest.raises(InvalidInputError, match="fps"):
        RoTipCameraConfig("0", fps=0.0)
