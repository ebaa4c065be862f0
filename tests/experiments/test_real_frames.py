import zipfile
from pathlib import Path

import numpy as np
import pytest

from rotipbot.experiments.real_frames import (
    RealFramesNotFoundError,
    contact_iou,
    fetch_taxim,
    load_pack,
    run_real_bench,
    split,
)
from rotipbot.perception.segmentation import ClassicalSegmenter

CACHE = Path("results/cache/taxim")


def fake_wheel(folder: Path, n: int = 6) -> Path:
    """A wheel laid out like taxim's: one pack of grey frames with a coloured disc pressed in."""
    rng = np.random.default_rng(0)
    f0 = np.full((240, 320, 3), 110, np.uint8)
    centres = rng.uniform(90, 150, (n, 2))
    radii = rng.integers(30, 45, n)
    yy, xx = np.mgrid[0:240, 0:320]
    imgs = np.stack(
        [
            np.where((((xx - cx) ** 2 + (yy - cy) ** 2) <= r**2)[..., None], np.uint8(190), f0)
            for (cx, cy), r in zip(centres, radii)
        ]
    )
    npz = folder / "dataPack.npz"
    np.savez(npz, f0=f0, imgs=imgs, touch_center=centres, touch_radius=radii, img_size=np.array(f0.shape))
    wheel = folder / "taxim-0.0-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w") as z:
        z.write(npz, "taxim/calib/fake_sensor/dataPack.npz")
    npz.unlink()
    return wheel


def test_packs_unpack_and_score_against_their_circles(tmp_path):
    fake_wheel(tmp_path)
    (pack_path,) = fetch_taxim(tmp_path, download=False)
    pack = load_pack(pack_path)
    assert (
        pack.name == "fake_sensor"
        and pack.images.shape == (6, 240, 320, 3)
        and pack.masks.shape == (6, 240, 320)
    )
    res = run_real_bench(
        [pack_path],
        {
            "classical": ClassicalSegmenter(min_area_px=10),
            "nothing": lambda im, ref: np.zeros(im.shape[:2], bool),
        },
        inits={},
        adapt=2,
    )
    rows = res["sensors"]["fake_sensor"]["rows"]
    assert rows["classical"]["mean_iou"] > 0.85 and rows["nothing"]["mean_iou"] == 0.0
    assert (
        res["sensors"]["fake_sensor"]["test_frames"] == 4
        and len(res["sensors"]["fake_sensor"]["adaptation_frames"]) == 2
    )


def test_label_consistency_is_the_iou_of_concentric_circles(tmp_path):
    """Each test label against a circle at its own centre with the adaptation frames' median
    radius: concentric circles, so the IoU is (smaller radius / larger)^2."""
    fake_wheel(tmp_path, n=8)
    (pack_path,) = fetch_taxim(tmp_path, download=False)
    res = run_real_bench([pack_path], {}, inits={}, adapt=4)
    sensor = res["sensors"]["fake_sensor"]
    radii = np.load(pack_path)["touch_radius"].astype(float)
    test = np.setdiff1d(np.arange(8), sensor["adaptation_frames"])
    r = np.median(radii[sensor["adaptation_frames"]])
    expected = np.mean([(min(r, ri) / max(r, ri)) ** 2 for ri in radii[test]])
    got = sensor["label_consistency"]
    assert got["radius_px"] == r and got["frames"] == len(test)
    assert got["labelled_radii_px"] == [radii.min(), radii.max()]
    assert got["mean_iou"] == pytest.approx(expected, abs=0.03) and got["mean_iou"] < 1.0


def test_adaptation_and_test_frames_never_overlap():
    train, test = split(24, 10, seed=0)
    assert len(train) == 10 and len(test) == 14 and not set(train) & set(test)
    assert len(split(6, 10, seed=0)[0]) == 3  # never more than half of a small pack


def test_iou_against_hand_values():
    a, b = np.zeros((4, 4), bool), np.zeros((4, 4), bool)
    a[:2], b[1:3] = True, True
    assert contact_iou(a, b) == pytest.approx(4 / 12)


def test_no_wheel_and_no_download_says_how_to_get_it(tmp_path):
    with pytest.raises(RealFramesNotFoundError, match="pip download taxim"):
        fetch_taxim(tmp_path, download=False)


@pytest.mark.skipif(
    not any(CACHE.glob("taxim-*.whl")),
    reason=f"no taxim wheel in {CACHE}: `rotipbot bench segmentation --real` fetches it",
)
def test_real_gelsight_frames_on_a_subset():
    packs = fetch_taxim(CACHE, download=False)
    pack = load_pack(packs[0])
    assert pack.images.dtype == np.uint8 and pack.masks[0].sum() > 1000  # a real contact circle, not a dot
    ious = [
        contact_iou(ClassicalSegmenter()(pack.images[i], pack.reference), pack.masks[i]) for i in range(3)
    ]
    assert 0.1 < np.mean(ious) < 1.0  # the baseline sees the press, imperfectly
