import cv2
import numpy as np
import pytest

from rotipbot.perception.window import contact_centre, crop_window, paste_window, window_origin


def test_crop_window_copies_the_region_and_pads_outside():
    img = np.arange(480 * 640 * 3, dtype=np.uint32).reshape(480, 640, 3).astype(np.uint8)
    win, (x0, y0) = crop_window(img, (10.0, 200.0), 320)
    assert (x0, y0) == (-150, 40) and win.shape == (320, 320, 3)
    assert np.all(win[:, :150] == 114)  # left of the image
    assert np.array_equal(win[:, 150:], img[40:360, 0:170])
    mask, _ = crop_window(np.ones((480, 640), np.float32), (10.0, 200.0), 320, fill=0.0)
    assert mask[:, :150].sum() == 0 and np.all(mask[:, 150:] == 1)


def test_contact_centre_of_a_disc_and_of_nothing():
    mask = np.zeros((480, 640), bool)
    v, u = np.mgrid[0:480, 0:640]
    mask[(u - 400) ** 2 + (v - 100) ** 2 < 30**2] = True
    assert contact_centre(mask) == pytest.approx((400.0, 100.0), abs=0.01)
    assert contact_centre(np.zeros((480, 640), bool)) == (319.5, 239.5)


@pytest.mark.parametrize("centre", [(333.3, 251.7), (20.0, 30.0), (630.0, 470.0)])
def test_a_window_seen_at_half_scale_lines_up_with_the_half_scale_frame(centre):
    """What a window model sees at 1/2 scale, pasted back, is the frame at 1/2 scale there:
    the grid the ends come back on is the frame's (no half-pixel shift, any edge of the image)."""
    v, u = np.mgrid[0:480, 0:640].astype(np.float32)
    frame = (u * 0.3 + v * 0.2).astype(np.float32)  # smooth, so area averaging commutes with cropping
    half = cv2.resize(frame, (320, 240), interpolation=cv2.INTER_AREA)
    win, (x0, y0) = crop_window(frame, centre, 128, step=2, fill=-1.0)
    assert x0 % 2 == 0 and y0 % 2 == 0 and (x0, y0) == window_origin(centre, 128, 2)
    seen = cv2.resize(win, (64, 64), interpolation=cv2.INTER_AREA)
    back = paste_window(seen, (x0 // 2, y0 // 2), (240, 320), np.nan)
    inside = np.isfinite(back)
    inside &= cv2.erode(inside.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)  # not the pad's rim
    assert inside.sum() > 300
    np.testing.assert_allclose(back[inside], half[inside], atol=1e-3)
