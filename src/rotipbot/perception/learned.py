"""Learned contact segmentation: DeepLabV3+ trained with PyTorch, run with onnxruntime.

Training needs the optional extra ``rotipbot[train]`` (torch, segmentation-models-pytorch);
using a trained model needs only onnxruntime. Each model is an ``.onnx`` file with a
``.json`` card beside it (input size, normalisation, how it was trained).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from rotipbot._atomic import write_atomic, write_json
from rotipbot.exceptions import RotipbotError
from rotipbot.perception.segmentation import check_image

MEAN = np.array([0.485, 0.456, 0.406], np.float32) * 255
STD = np.array([0.229, 0.224, 0.225], np.float32) * 255
PAPER_SGD = {"lr": 1e-5, "momentum": 0.9, "weight_decay": 5e-4}  # Appendix A


class ModelNotFoundError(RotipbotError):
    pass


def shipped_model() -> Path | None:
    """The segmentation model shipped with the package, if this checkout has one."""
    p = Path(__file__).parent / "models" / "segmentation.onnx"
    return p if p.is_file() else None


def _size(input_size: int) -> tuple[int, int]:
    """(height, width) for a 4:3 sensor image whose width is ``input_size``, both multiples of 16."""
    w = input_size
    h = int(round(w * 0.75 / 16)) * 16
    return h, w


def preprocess(image: NDArray[np.uint8], input_size: int) -> NDArray[np.float32]:
    h, w = _size(input_size)
    x = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)
    return ((x - MEAN) / STD).transpose(2, 0, 1)[None]


class OnnxSegmenter:
    """Contact mask of a tactile image from a trained model, through onnxruntime."""

    def __init__(self, path: str | os.PathLike[str], threads: int = 2) -> None:
        p = Path(path)
        card = p.with_suffix(".json")
        if not p.is_file() or not card.is_file():
            raise ModelNotFoundError(f"no model at {p} (with its card {card.name}); create one with `rotipbot train segmentation`")
        try:
            import onnxruntime as ort
        except ImportError as exc:  # pragma: no cover
            raise ModelNotFoundError("onnxruntime is needed to run learned models: pip install onnxruntime") from exc
        self.card = json.loads(card.read_text())
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")  # idle threads must not spin: two models and the physics share the cores
        opts.inter_op_num_threads = 1
        self.session = ort.InferenceSession(str(p), opts, providers=["CPUExecutionProvider"])
        self.input_size = int(self.card["input_size"])
        self.shape = tuple(self.card["image_shape"])

    def __call__(self, image: NDArray[np.uint8]) -> NDArray[np.bool_]:
        img = check_image(image, self.shape)
        logits = self.session.run(None, {"image": preprocess(img, self.input_size)})[0][0]
        prob = logits[1] - logits[0]
        return cv2.resize(prob, (self.shape[1], self.shape[0]), interpolation=cv2.INTER_LINEAR) > 0


def _load_split(folder: Path, input_size: int, limit: int | None = None) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Images at the network's input size and, per low-resolution pixel, the share of it that
    is contact: the boundary the model learns then sits where the full-resolution one does
    (a nearest-neighbour mask moves it by up to a source pixel, and 94 % of the shipped
    model's errors lie within 3 px of the boundary)."""
    images = sorted((folder / "images").glob("*.png"))[:limit]
    if not images:
        raise RotipbotError(f"no images in {folder / 'images'}: write a dataset with `rotipbot data segmentation`")
    h, w = _size(input_size)
    xs, ys = [], []
    for p in images:
        img = cv2.imread(str(p))[:, :, ::-1]
        m = cv2.imread(str(folder / "masks" / p.name), cv2.IMREAD_GRAYSCALE)
        xs.append(preprocess(img, input_size)[0])
        ys.append(cv2.resize((m > 127).astype(np.float32), (w, h), interpolation=cv2.INTER_AREA))
    return np.stack(xs), np.stack(ys)


def miou(pred: NDArray[np.bool_], truth: NDArray[np.bool_]) -> float:
    """Mean IoU over the two classes (background, contact), summed over all pixels of a set."""
    ious = []
    for cls in (False, True):
        inter = np.logical_and(pred == cls, truth == cls).sum()
        union = np.logical_or(pred == cls, truth == cls).sum()
        ious.append(inter / union if union else 1.0)
    return float(np.mean(ious))


def train_segmentation(
    data: Path,
    out: Path,
    encoder: str = "mobilenet_v2",
    input_size: int = 256,
    epochs: int = 4,
    batch_size: int = 8,
    optimizer: str = "sgd-paper",
    lr: float | None = None,
    seed: int = 0,
    threads: int = 2,
    limit: int | None = None,
    checkpoint: Path | None = None,
    progress: Callable[[Iterable[Any]], Iterable[Any]] = lambda x: x,
) -> dict[str, Any]:
    """Train DeepLabV3+ (no pretrained weights: nothing is downloaded) with cross-entropy
    against soft (area-coverage) targets, export ONNX + card; ``checkpoint``: where to keep
    the torch weights too."""
    try:
        import segmentation_models_pytorch as smp
        import torch
    except ImportError as exc:
        raise RotipbotError("training needs the extra: pip install -e '.[train]'") from exc
    torch.manual_seed(seed)
    np.random.seed(seed)
    torch.set_num_threads(threads)
    x, y = _load_split(data / "train", input_size, limit)
    model = smp.DeepLabV3Plus(encoder_name=encoder, encoder_weights=None, classes=2)
    if optimizer == "sgd-paper":
        opt = torch.optim.SGD(model.parameters(), lr=lr or PAPER_SGD["lr"], momentum=PAPER_SGD["momentum"], weight_decay=PAPER_SGD["weight_decay"])
    elif optimizer == "adam":
        opt = torch.optim.Adam(model.parameters(), lr=lr or 1e-3)
    else:
        raise RotipbotError(f"optimizer must be 'adam' or 'sgd-paper', got {optimizer!r}")
    loss_fn = torch.nn.CrossEntropyLoss()
    rng = np.random.default_rng(seed)
    losses = []
    t0 = time.perf_counter()
    model.train()
    steps = [(e, i) for e in range(epochs) for i in range(0, len(x), batch_size)]
    order = None
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=len(steps)) if optimizer == "adam" else None
    for _epoch, i in progress(steps):
        if i == 0:
            order = rng.permutation(len(x))
        idx = order[i : i + batch_size]
        if len(idx) < 2:  # batch norm needs two samples
            continue
        xb, share = torch.from_numpy(x[idx]), torch.from_numpy(y[idx])
        yb = torch.stack([1 - share, share], 1)  # class probabilities per pixel
        opt.zero_grad()
        loss = loss_fn(model(xb), yb)
        loss.backward()
        opt.step()
        if schedule is not None:
            schedule.step()
        losses.append(loss.item())
    train_s = time.perf_counter() - t0
    model.eval()
    if checkpoint is not None:
        checkpoint.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(checkpoint, lambda p: torch.save(model.state_dict(), p))
    h, w = _size(input_size)
    dummy = torch.zeros(1, 3, h, w)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(out, lambda p: torch.onnx.export(model, dummy, str(p), input_names=["image"], output_names=["logits"], opset_version=17, dynamo=False))
    import onnxruntime as ort

    probe = torch.from_numpy(x[:1])
    with torch.no_grad():
        ref = model(probe).numpy()
    got = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"]).run(None, {"image": probe.numpy()})[0]
    card = {
        "onnx_max_abs_diff": float(np.abs(ref - got).max()),  # the exported graph computes what torch does
        "architecture": "DeepLabV3+", "encoder": encoder, "encoder_weights": None, "input_size": input_size, "input_hw": [h, w],
        "image_shape": [480, 640], "normalisation": "ImageNet mean/std on RGB 0-255", "classes": ["background", "contact"],
        "optimizer": optimizer, "lr": lr or (PAPER_SGD["lr"] if optimizer == "sgd-paper" else 1e-3),
        "schedule": "cosine" if schedule is not None else "constant", "epochs": epochs,
        "batch_size": batch_size, "targets": "soft (area coverage)", "seed": seed, "train_images": len(x), "train_seconds": train_s,
        "loss_first": losses[0] if losses else None, "loss_last": losses[-1] if losses else None, "data": str(data),
    }
    write_json(out.with_suffix(".json"), card)
    return {**card, "losses": losses}
