from rotipbot.experiments.segmentation import run_segmentation_bench, write_segmentation
from rotipbot.tactile import load_optics
from rotipbot.tactile.datasets import SegmentationSetConfig, write_segmentation_set


def test_bench_rows_and_files(model, tmp_path):
    scenes = (("flat", 1.0),)
    write_segmentation_set(
        model,
        load_optics(),
        tmp_path / "data",
        SegmentationSetConfig(base_images=6, augmentations=2, scenes=scenes, randomisation=None, seed=1),
    )
    res = run_segmentation_bench(tmp_path / "data", models=[])
    row, otsu = res["rows"]
    assert set(row) >= {"segmenter", "miou", "frames_per_second"} and res["val_images"] == 4
    assert otsu["segmenter"].startswith("Otsu") and 0.0 < otsu["miou"] <= 1.0
    assert res["host"]["reference_ms"] > 0  # how fast the machine was when it timed the rows
    assert (
        row["miou"] > 0.85
    )  # each image with its own sensor's reference, augmented alike: the baseline works
    js, png = write_segmentation(res, tmp_path / "out")
    assert js.exists() and png.read_bytes()[:4] == b"\x89PNG"
