import hashlib

import cv2
import numpy as np
import pytest

from rotipbot.exceptions import InvalidInputError
from rotipbot.tactile import load_optics
from rotipbot.tactile.datasets import (
    EdgeSetConfig,
    SegmentationSetConfig,
    edge_sequence,
    feeding_sequence,
    write_edge_manifest,
    write_edge_set,
    write_segmentation_set,
)
from rotipbot.tactile.render import TactileRenderer


def digest(folder):
    return hashlib.sha256(b"".join(p.read_bytes() for p in sorted(folder.rglob("*.png")))).hexdigest()


def test_segmentation_set_is_reproducible_and_split(model, tmp_path):
    cfg = SegmentationSetConfig(base_images=10, augmentations=2, seed=3)
    m1 = write_segmentation_set(model, load_optics(), tmp_path / "a", cfg)
    write_segmentation_set(model, load_optics(), tmp_path / "b", cfg)
    assert m1["counts"] == {"train": 14, "val": 6}
    assert digest(tmp_path / "a") == digest(tmp_path / "b")
    masks = sorted((tmp_path / "a" / "train" / "masks").glob("*.png"))
    images = sorted((tmp_path / "a" / "train" / "images").glob("*.png"))
    references = sorted((tmp_path / "a" / "train" / "references").glob("*.png"))
    assert [p.name for p in masks] == [p.name for p in images] == [p.name for p in references]
    m = cv2.imread(str(masks[0]), cv2.IMREAD_GRAYSCALE)
    assert m.shape == (480, 640) and set(np.unique(m)) <= {0, 255}
    # validation base images are never augmented into training: no shared base index
    val_bases = {p.name[:4] for p in (tmp_path / "a" / "val" / "images").glob("*.png")}
    assert not val_bases & {p.name[:4] for p in images}


def test_edge_set_yolo_labels(model, tmp_path, rng):
    cfg = EdgeSetConfig(
        materials=("printer",), sequences=2, frames_per_sequence=4, speeds_deg_s=(90.0,), val_fraction=0.5
    )
    man = write_edge_set(model, load_optics(), tmp_path, cfg)
    assert man["counts"] == {"train": 4, "val": 4}
    assert "names:" in (tmp_path / "data.yaml").read_text()
    rows = [line.split() for p in (tmp_path / "labels").rglob("*.txt") for line in p.read_text().splitlines()]
    assert rows, "some frames show sheet corners"
    for cls, *box in rows:
        assert cls in ("0", "1") and all(0.0 <= float(v) <= 1.0 for v in box)


def test_edge_sequence_moves_the_corners_with_the_feed(model, rng):
    seq = edge_sequence(model, TactileRenderer(model, load_optics()), "printer", 90.0, 5, rng)
    assert len(seq.images) == 5 and seq.offsets.shape[0] == 5
    assert np.allclose(np.diff(seq.offsets, axis=0), seq.feed_per_frame)  # every corner advances by the feed


def test_straight_sheet_ends_are_edges_and_corners_are_corners(model, rng):
    """Straight-ended stacks (the class corners alone leave rare) label only edges; corner
    stacks label corners wherever a whole corner lies inside the contact."""
    renderer = TactileRenderer(model, load_optics())
    straight = [
        b.label
        for _ in range(3)
        for boxes in edge_sequence(model, renderer, "printer", 90.0, 6, rng, straight_fraction=1.0).boxes
        for b in boxes
    ]
    corners = [
        b.label
        for _ in range(3)
        for boxes in edge_sequence(model, renderer, "printer", 90.0, 6, rng, straight_fraction=0.0).boxes
        for b in boxes
    ]
    assert straight and set(straight) == {"edge"}
    assert "corner" in corners


def test_edge_manifest_merges_sources(model, tmp_path):
    cfg = EdgeSetConfig(
        materials=("printer",), sequences=1, frames_per_sequence=2, speeds_deg_s=(90.0,), val_fraction=0.0
    )
    write_edge_set(model, load_optics(), tmp_path, cfg)
    merged = write_edge_manifest(tmp_path, {"source": "sim", "counts": {"train": 5, "val": 1}}, "rgb")
    assert merged["counts"] == {"train": 7, "val": 1} and set(merged["parts"]) == {"analytic", "sim"}
    again = write_edge_set(model, load_optics(), tmp_path, cfg)  # rewriting one source replaces its part
    assert again["counts"] == {"train": 7, "val": 1} and again["input_mode"] == "rgb"
    with pytest.raises(InvalidInputError, match="holds rgb windows; relative ones cannot join"):
        write_edge_manifest(tmp_path, {"source": "sim", "counts": {"train": 5, "val": 1}}, "relative")


def test_a_relative_edge_set_holds_the_windows_change_against_the_reference(model, tmp_path):
    """Same seed, same frames and labels in both inputs' sets; the relative windows are
    mid-grey (within camera noise) wherever nothing touches, most of the window, the rgb
    ones show the membrane's shading there; a mode no detector knows is refused."""
    base = dict(
        materials=("coated",), sequences=1, frames_per_sequence=3, speeds_deg_s=(90.0,), val_fraction=0.0
    )
    write_edge_set(model, load_optics(), tmp_path / "rgb", EdgeSetConfig(**base))
    man = write_edge_set(model, load_optics(), tmp_path / "rel", EdgeSetConfig(**base, input_mode="relative"))
    assert man["input_mode"] == "relative"
    pngs = sorted((tmp_path / "rel" / "images" / "train").glob("*.png"))
    assert len(pngs) == 3
    for png in pngs:
        rel, rgb = cv2.imread(str(png)), cv2.imread(str(tmp_path / "rgb" / "images" / "train" / png.name))
        still = [float((np.abs(im.astype(int) - 128) <= 16).all(axis=2).mean()) for im in (rel, rgb)]
        assert still[0] > 0.8 and still[1] < 0.2
        labels = [tmp_path / d / "labels" / "train" / f"{png.stem}.txt" for d in ("rel", "rgb")]
        assert labels[0].read_text() == labels[1].read_text()
    with pytest.raises(InvalidInputError, match="unknown detector input"):
        EdgeSetConfig(input_mode="depth")


def test_complete_feeding_moves_one_sheet_at_a_time(model, rng):
    seq = feeding_sequence(model, TactileRenderer(model, load_optics()), "plastic", 270.0, 3, rng)
    moving = np.diff(seq.offsets, axis=0) > 0
    assert np.all(moving.sum(axis=1) == 1), "one sheet moves per frame"
    assert list(dict.fromkeys(np.argmax(moving, axis=1))) == [2, 1, 0], "top sheet first"
    assert sum(bool(b) for b in seq.boxes) >= 3
