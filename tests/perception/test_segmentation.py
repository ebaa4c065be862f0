"""The Otsu baseline against analytic contacts: a disc of changed shading on a textured,
vignetted membrane."""

import numpy as np
import pytest

from rotipbot.exceptions import InvalidInputError
from rotipbot.experiments.real_frames import contact_iou, disc
from rotipbot.perception.segmentation import OtsuBlobSegmenter


def _membrane(rng):
    yy, xx = np.mgrid[0:480, 0:640]
    vignette = 150 - 60 * (((xx - 320) / 320) ** 2 + ((yy - 240) / 240) ** 2)
    texture = rng.normal(0, 4, (480, 640, 3))
    return np.clip(vignette[..., None] + texture, 0, 255).astype(np.uint8)


def test_a_pressed_disc_is_found_and_a_fainter_smaller_change_left_out(rng):
    ref = _membrane(rng)
    img = ref.copy()
    press = disc((480, 640), np.array([400.0, 200.0]), 55.0)
    img[press] = np.clip(img[press].astype(int) + [60, -30, 20], 0, 255).astype(np.uint8)
    speck = disc((480, 640), np.array([120.0, 380.0]), 12.0)  # dust: smaller and fainter
    img[speck] = np.clip(img[speck].astype(int) + 25, 0, 255).astype(np.uint8)
    noisy = np.clip(img.astype(int) + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)
    mask = OtsuBlobSegmenter()(noisy, ref)
    assert contact_iou(mask, press) > 0.9 and not (mask & speck).any()


def test_the_reference_itself_is_no_contact_and_no_reference_is_refused(rng):
    ref = _membrane(rng)
    assert not OtsuBlobSegmenter()(ref, ref).any()
    with pytest.raises(InvalidInputError, match="no-contact frame"):
        OtsuBlobSegmenter()(ref, None)
    with pytest.raises(InvalidInputError, match="uint8"):
        OtsuBlobSegmenter()(ref.astype(np.float32), ref)
