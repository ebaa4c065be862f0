import numpy as np

from rotipbot.experiments.segmentation import run_segmentation_bench, write_segmentation
from rotipbot.tactile import TactileRenderer, load_optics
from rotipbot.tactile.datasets import SegmentationSetConfig, write_segmentation_set


def test_bench_rows_and_files(model, tmp_path):
    write_segmentation_set(model, load_optics(), tmp_path / "data", SegmentationSetConfig(base_images=6, augmentations=2, empty_fraction=0.0, seed=1))
    bg = TactileRenderer(model, load_optics()).render(np.zeros((480, 640), np.float32), rng=np.random.default_rng(0)).image
    res = run_segmentation_bench(tmp_path / "data", bg, models=[])
    (row,) = res["rows"]
    assert set(row) >= {"backbone", "input_size", "miou", "frames_per_second"}
    assert res["val_unaugmented"] == 2 and row["miou_unaugmented"] > 0.85  # aligned background: the baseline works
    js, png = write_segmentation(res, tmp_path / "out")
    assert js.exists() and png.read_bytes()[:4] == b"\x89PNG"
