import numpy as np
import pytest

from rotipbot.exceptions import MaskError
from rotipbot.geometry import angle_between, rotation_about
from rotipbot.perception import estimate_contact_plane
from rotipbot.sensor.synthetic import MaskImperfections, perturb_mask, plane_press_mask


def known_normal(tilt_deg, azimuth_deg):
    return (
        rotation_about("z", np.radians(azimuth_deg))
        @ rotation_about("x", np.radians(tilt_deg))
        @ np.array([0.0, 0.0, -1.0])
    )


@pytest.mark.parametrize("tilt, azimuth", [(0, 0), (20, 30), (45, 0), (45, 200), (-35, 90)])
def test_exact_mask_gives_known_plane(offset_model, rng, tilt, azimuth):
    n = known_normal(tilt, azimuth)
    mask = plane_press_mask(offset_model, n, 0.002)
    cp = estimate_contact_plane(mask, offset_model, rng)
    assert np.degrees(angle_between(cp.normal, n)) < 0.3  # orientation included: not up to sign
    # the fitted plane passes through the surface: depth r - d below the centre along -n
    r = offset_model.membrane.radius
    assert (cp.point - offset_model.membrane.centre) @ n == pytest.approx(-(r - 0.002), abs=1e-4)


def test_noisy_masks_stay_accurate(offset_model, rng):
    errs = []
    for _ in range(30):
        n = known_normal(rng.uniform(-45, 45), rng.uniform(0, 360))
        mask = perturb_mask(
            plane_press_mask(offset_model, n, rng.uniform(0.001, 0.0025)), rng, MaskImperfections()
        )
        errs.append(np.degrees(angle_between(estimate_contact_plane(mask, offset_model, rng).normal, n)))
    assert np.mean(errs) < 1.2 and np.max(errs) < 4.0


def test_spurious_blob_heavy_mask_is_rejected_as_outliers(model, rng):
    n = known_normal(30, 10)
    mask = plane_press_mask(model, n, 0.0015)
    noisy = perturb_mask(mask, rng, MaskImperfections(jitter_px=0.0, max_blobs=0, occlusion=(0.3, 0.3)))
    import cv2

    noisy = noisy.astype(np.uint8)
    for c in [(60, 60), (580, 420), (100, 400), (550, 80)]:
        cv2.circle(noisy, c, 25, 1, -1)  # far-away false contacts
    cp = estimate_contact_plane(noisy, model, rng)
    assert np.degrees(angle_between(cp.normal, n)) < 1.0
    assert cp.plane.inlier_ratio < 0.7  # the blobs and the occlusion cut were recognised as outliers


def test_mask_errors(model):
    with pytest.raises(MaskError, match="480x640"):
        estimate_contact_plane(np.ones((640, 480), bool), model)
    with pytest.raises(MaskError, match="empty"):
        estimate_contact_plane(np.zeros((480, 640), bool), model)
    small = np.zeros((480, 640), bool)
    small[200:203, 300:303] = True
    with pytest.raises(MaskError, match="below the minimum"):
        estimate_contact_plane(small, model)
    with pytest.raises(MaskError, match="dtype"):
        estimate_contact_plane(np.ones((480, 640), np.float32), model)


@pytest.mark.parametrize(
    "draw, match",
    [
        (
            lambda m: m.__setitem__((slice(None), slice(0, 20)), True),
            "passes through the camera",
        ),  # a strip along the border
        (
            lambda m: m.__setitem__((slice(100, 400), slice(300, 302)), True),
            "passes through the camera",
        ),  # a straight line
        (
            lambda m: m.__setitem__((slice(0, 9), slice(0, 9)), True),
            "distinct points|nearly a line",
        ),  # a corner blob
    ],
)
def test_degenerate_boundaries_are_refused(model, draw, match):
    from rotipbot.exceptions import PlaneFitError

    mask = np.zeros((480, 640), bool)
    draw(mask)
    with pytest.raises(PlaneFitError, match=match):
        estimate_contact_plane(mask, model)
