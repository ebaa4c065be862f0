"""Learned contact segmentation: trained with PyTorch (segmentation-models-pytorch), run with onnxruntime.

Training needs the optional extra ``rotipbot[train]`` (torch, segmentation-models-pytorch);
using a trained model needs only onnxruntime. Each model is an ``.onnx`` file with a
``.json`` card beside it (architecture, input, how it was trained) and, for fine-tuning,
its trainable weights (``.npz``).

Inputs: ``relative`` models see how each pixel changed against the sensor's no-contact
frame, ``5 (I - R) / (R + 16)`` per channel, so that what does not change with contact
(LED colours, membrane tint, vignetting, exposure, dust) cancels out; ``rgb`` models see the
frame alone (ImageNet normalisation), as the paper's DeepLabV3+ does.
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from rotipbot._atomic import write_atomic, write_json
from rotipbot.exceptions import InvalidInputError, RotipbotError
from rotipbot.perception.segmentation import check_image
from rotipbot.perception.window import contact_centre, crop_window, paste_window, window_origin

MEAN = np.array([0.485, 0.456, 0.406], np.float32) * 255
STD = np.array([0.229, 0.224, 0.225], np.float32) * 255
PAPER_SGD = {"lr": 1e-5, "momentum": 0.9, "weight_decay": 5e-4}  # Appendix A
INPUTS = ("relative", "rgb")
DEFAULT_ARCH: dict[str, Any] = {
    "arch": "Unet",
    "encoder_name": "mobilenet_v2",
    "encoder_depth": 4,
    "decoder_channels": [64, 32, 16, 8],
}


class ModelNotFoundError(RotipbotError):
    pass


def read_card(path: Path) -> dict[str, Any]:
    """A model's JSON card, or an error naming the file."""
    try:
        card = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ModelNotFoundError(f"unreadable model card {path}: {exc}") from exc
    if not isinstance(card, dict):
        raise ModelNotFoundError(f"model card {path} must be a JSON object")
    return card


def shipped_model() -> Path | None:
    """The segmentation model shipped with the package, if this checkout has one."""
    p = Path(__file__).parent / "models" / "segmentation.onnx"
    return p if p.is_file() else None


CHANGE_LEVEL = 3.0  # grey levels of smoothed change against the reference: below it nothing touched
CHANGE_REACH_PX = 15  # a contact's faint rim lies this close to where the membrane visibly changed


_SHRUNK: dict[tuple[int, tuple[int, int]], tuple[NDArray[np.uint8], NDArray[np.float32]]] = {}
_SHRUNK_LOCK = threading.Lock()


def shrink(image: NDArray[np.uint8], size: tuple[int, int], reference: bool = False) -> NDArray[np.float32]:
    """``image`` area-averaged to ``size`` (w, h), as float. A sensor's reference frame is
    the same array for every frame it takes, so its shrunk copies are kept (a few sizes of
    the last references) instead of being recomputed at 30 Hz for each tip."""
    if not reference:
        return cv2.resize(image, size, interpolation=cv2.INTER_AREA).astype(np.float32)
    key = (id(image), size)
    with _SHRUNK_LOCK:  # both tips' frames may be segmented at once
        hit = _SHRUNK.get(key)
        if hit is not None and hit[0] is image:
            return hit[1]
        out = cv2.resize(image, size, interpolation=cv2.INTER_AREA).astype(np.float32)
        if len(_SHRUNK) >= 8:
            _SHRUNK.pop(next(iter(_SHRUNK)))
        _SHRUNK[key] = (image, out)  # holding the array keeps its id from being reused
        return out


def changed(image: NDArray[np.uint8], reference: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """Where the frame differs from the no-contact frame by more than camera noise (the
    signed change averaged over a few pixels, so noise cancels and shading does not),
    widened by ``CHANGE_REACH_PX``; computed at a quarter of the resolution, as the change
    is smooth. A segmenter must not call contact where nothing changed: trained on frames
    with noise, one sees "contact" at the apex of a noiseless free tip."""
    h, w = image.shape[:2]
    small = (w // 4, h // 4)
    d = cv2.GaussianBlur(shrink(image, small) - shrink(reference, small, reference=True), (0, 0), 0.75)
    near = (np.abs(d).max(axis=2) > CHANGE_LEVEL).astype(np.uint8)
    r = max(1, CHANGE_REACH_PX // 4)
    near = cv2.dilate(near, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
    return cv2.resize(near, (w, h), interpolation=cv2.INTER_NEAREST) > 0


def relative_change(image: NDArray[np.float32], reference: NDArray[np.float32]) -> NDArray[np.float32]:
    """``5 (I - R) / (R + 16)``, clipped to +-5: how each pixel changed against the sensor's
    no-contact frame, the input of every ``relative`` model."""
    return np.clip(5.0 * (image - reference) / (reference + 16.0), -5.0, 5.0)


def relative_image(image: NDArray[np.uint8], reference: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """:func:`relative_change` as an 8-bit image for models trained from image files (the
    YOLO detector): no change is mid-grey, +-2.5 are 0 and 255 (a contact's change stays
    within that, and the faint step of a thin sheet's end keeps about two grey levels per
    level of the frame)."""
    rel = relative_change(image.astype(np.float32), reference.astype(np.float32))
    out: NDArray[np.uint8] = np.clip(np.rint(127.5 + 51.0 * rel), 0, 255).astype(np.uint8)
    return out


def window_step(crop: int, hw: Sequence[int]) -> int:
    """Sensor pixels per network pixel of a model that looks at a ``crop`` window, or an
    error for a window the network does not tile evenly."""
    if int(hw[0]) != int(hw[1]) or crop % int(hw[0]):
        raise RotipbotError(f"a {crop} px window needs a square network input that divides it, got {hw}")
    return crop // int(hw[0])


def preprocess(
    image: NDArray[np.uint8],
    reference: NDArray[np.uint8] | None,
    input_mode: str,
    hw: Sequence[int],
    crop: int | None = None,
    centre: tuple[float, float] | None = None,
) -> NDArray[np.float32]:
    """The network's input (1, 3, h, w) from a frame and, for ``relative`` models, the
    sensor's no-contact frame; for a model that looks at a ``crop`` window, the window
    around ``centre`` (where the contact is)."""
    if crop is not None:
        if centre is None:
            raise InvalidInputError("this model looks at a window around the contact: give its centre (u, v)")
        step = window_step(crop, hw)
        image = crop_window(image, centre, crop, step)[0]
        reference = None if reference is None else crop_window(reference, centre, crop, step)[0]
    size = (int(hw[1]), int(hw[0]))
    x = shrink(image, size)
    if input_mode == "rgb":
        x = (x - MEAN) / STD
    elif input_mode == "relative":
        if reference is None:
            raise InvalidInputError(
                "this segmenter compares each frame with the sensor's no-contact frame: give the reference (TactileFrame.reference)"
            )
        r = shrink(reference, size, reference=crop is None)  # a window moves with the contact
        x = relative_change(x, r)
    else:
        raise RotipbotError(f"unknown segmenter input {input_mode!r}; expected one of {INPUTS}")
    return x.transpose(2, 0, 1)[None]


def _card_input(card: dict[str, Any]) -> tuple[str, list[int]]:
    return str(card.get("input", "rgb")), [int(v) for v in card["input_hw"]]


class OnnxSegmenter:
    """Contact mask of a tactile image from a trained model, through onnxruntime."""

    def __init__(self, path: str | os.PathLike[str], threads: int = 2) -> None:
        p = Path(path)
        card = p.with_suffix(".json")
        if not p.is_file() or not card.is_file():
            raise ModelNotFoundError(
                f"no model at {p} (with its card {card.name}); create one with `rotipbot train segmentation`"
            )
        try:
            import onnxruntime as ort
        except ImportError as exc:  # pragma: no cover
            raise ModelNotFoundError(
                "onnxruntime is needed to run learned models: pip install onnxruntime"
            ) from exc
        self.card = read_card(card)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.add_session_config_entry(
            "session.intra_op.allow_spinning", "0"
        )  # idle threads must not spin: two models and the physics share the cores
        opts.inter_op_num_threads = 1
        self.session = ort.InferenceSession(str(p), opts, providers=["CPUExecutionProvider"])
        self.input_mode, self.input_hw = _card_input(self.card)
        self.shape = tuple(self.card["image_shape"])
        self.crop: int | None = int(self.card["crop"]) if self.card.get("crop") else None
        self.step = 1 if self.crop is None else window_step(self.crop, self.input_hw)
        seen = (
            f"a {self.crop} px window at {self.input_hw[1]}x{self.input_hw[0]}"
            if self.crop
            else f"{self.input_hw[1]}x{self.input_hw[0]}"
        )
        mixed = ", colour-mixed" if self.card.get("augment") == COLOUR_MIX else ""
        self.name = (
            f"{self.card['architecture']} / {self.card['encoder']} @ {seen} ({self.input_mode}{mixed})"
        )

    @property
    def needs_reference(self) -> bool:
        return self.input_mode == "relative"

    @property
    def finds_edges(self) -> bool:
        """Whether the model also marks the sheets' ends (a third output channel)."""
        return "edge" in self.card.get("classes", ())

    def predict(
        self,
        image: NDArray[np.uint8],
        reference: NDArray[np.uint8] | None = None,
        centre: tuple[float, float] | None = None,
    ) -> tuple[NDArray[np.bool_], NDArray[np.float32] | None]:
        """The contact mask at the sensor's resolution and, for a model that finds edges, the
        probability of a sheet's end per network pixel (``input_hw``; for a model that looks
        at a window around the contact, ``centre``, the whole frame at the network's scale,
        0 outside the window)."""
        img = check_image(image, self.shape)
        ref = None if reference is None else check_image(reference, self.shape)
        x = preprocess(img, ref, self.input_mode, self.input_hw, self.crop, centre)
        logits = self.session.run(None, {"image": x})[0][0]
        margin, edges = logits[1] - logits[0], None
        if self.finds_edges:
            edges = (1.0 / (1.0 + np.exp(-logits[2]))).astype(np.float32)
        if self.crop is not None:
            assert centre is not None
            x0, y0 = window_origin(centre, self.crop, self.step)
            grid = (self.shape[0] // self.step, self.shape[1] // self.step)
            at = (x0 // self.step, y0 // self.step)
            margin = paste_window(margin, at, grid, -1.0)
            edges = None if edges is None else paste_window(edges, at, grid, 0.0)
        contact = cv2.resize(margin, (self.shape[1], self.shape[0]), interpolation=cv2.INTER_LINEAR) > 0
        if ref is not None:
            contact &= changed(img, ref)
        return contact, edges

    def __call__(
        self,
        image: NDArray[np.uint8],
        reference: NDArray[np.uint8] | None = None,
        centre: tuple[float, float] | None = None,
    ) -> NDArray[np.bool_]:
        return self.predict(image, reference, centre)[0]


def read_split(
    folder: Path, with_reference: bool = True, limit: int | None = None
) -> Iterator[tuple[str, NDArray[np.uint8], NDArray[np.uint8] | None, NDArray[np.bool_]]]:
    """(name, RGB frame, RGB reference or None, mask) of each sample of a dataset split
    (``images/``, ``references/``, ``masks/``, as ``data segmentation`` and ``calibrate
    presses`` write them), or an error naming what is missing."""
    images = sorted((folder / "images").glob("*.png"))[:limit]
    if not images:
        raise RotipbotError(
            f"no images in {folder / 'images'}: write a dataset with `rotipbot data segmentation` or `rotipbot calibrate presses`"
        )
    for p in images:
        img = cv2.imread(str(p))
        ref = cv2.imread(str(folder / "references" / p.name)) if with_reference else None
        m = cv2.imread(str(folder / "masks" / p.name), cv2.IMREAD_GRAYSCALE)
        if img is None or m is None or (with_reference and ref is None):
            raise RotipbotError(
                f"{folder}: {p.name} lacks its mask or its no-contact frame (references/); rewrite it with `rotipbot data segmentation`"
            )
        yield (
            p.name,
            np.asarray(img[:, :, ::-1], np.uint8).copy(),
            None if ref is None else np.asarray(ref[:, :, ::-1], np.uint8).copy(),
            m > 127,
        )


CENTRE_JITTER_PX = 12.0  # a window model meets the centroid of a segmented, not the true, contact


def load_split(
    folder: Path,
    input_mode: str,
    hw: Sequence[int],
    limit: int | None = None,
    crop: int | None = None,
    rng: np.random.Generator | None = None,
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """Network inputs of a dataset split and, per low-resolution pixel, the share of it that
    is contact and the share that lies on a sheet's end (NaN for samples without edge
    labels, ``edges/``): the boundary the model learns then sits where the full-resolution
    one does (a nearest-neighbour mask moves it by up to a source pixel, and most errors
    lie within a few pixels of the boundary). For a ``crop`` model, the window around the
    true contact's centroid, moved by up to ``CENTRE_JITTER_PX`` where ``rng`` is given."""
    h, w = int(hw[0]), int(hw[1])
    xs, ys, es = [], [], []
    for name, img, ref, m in read_split(folder, input_mode == "relative", limit):
        edge_file = folder / "edges" / name
        e = cv2.imread(str(edge_file), cv2.IMREAD_GRAYSCALE) if edge_file.is_file() else None
        e_full = None if e is None else (e > 127).astype(np.float32)
        mask = m.astype(np.float32)
        centre = None
        if crop is not None:
            u, v = contact_centre(m)
            if rng is not None:
                u, v = (
                    u + rng.uniform(-CENTRE_JITTER_PX, CENTRE_JITTER_PX),
                    v + rng.uniform(-CENTRE_JITTER_PX, CENTRE_JITTER_PX),
                )
            centre = (u, v)
            step = window_step(crop, hw)
            mask = crop_window(mask, centre, crop, step, fill=0.0)[0]
            if e_full is not None:
                e_full = crop_window(e_full, centre, crop, step, fill=0.0)[0]
        xs.append(preprocess(img, ref, input_mode, hw, crop, centre)[0])
        ys.append(cv2.resize(mask, (w, h), interpolation=cv2.INTER_AREA))
        es.append(
            np.full((h, w), np.nan, np.float32)
            if e_full is None
            else cv2.resize(e_full, (w, h), interpolation=cv2.INTER_AREA)
        )
    return np.stack(xs), np.stack(ys), np.stack(es)


def miou(pred: NDArray[np.bool_], truth: NDArray[np.bool_]) -> float:
    """Mean IoU over the two classes (background, contact), summed over all pixels of a set."""
    ious = []
    for cls in (False, True):
        inter = np.logical_and(pred == cls, truth == cls).sum()
        union = np.logical_or(pred == cls, truth == cls).sum()
        ious.append(inter / union if union else 1.0)
    return float(np.mean(ious))


def _used_weights(model: Any, probe: Any) -> dict[str, NDArray[np.float32]]:
    """The state entries of the modules that the output depends on (a shallow encoder
    computes the backbone's later stages and discards them; the ONNX graph drops them too):
    what fine-tuning needs, without the dead weight."""
    model.zero_grad(set_to_none=True)
    model(probe).sum().backward()
    used = {n.rsplit(".", 1)[0] for n, p in model.named_parameters() if p.grad is not None}
    model.zero_grad(set_to_none=True)
    return {k: v.detach().cpu().numpy() for k, v in model.state_dict().items() if k.rsplit(".", 1)[0] in used}


def _build(smp_args: dict[str, Any], classes: int = 2) -> Any:
    import segmentation_models_pytorch as smp

    return smp.create_model(**smp_args, encoder_weights=None, in_channels=3, classes=classes)


EDGE_POS_WEIGHT = 5.0  # a sheet's end covers a few % of the contact: misses cost more than false marks
EDGE_PRIOR_LOGIT = -4.0
HEAD = "segmentation_head.0."  # smp's output convolution: one row per output channel


def _edge_threshold(model: Any, x: NDArray[np.float32], e: NDArray[np.float32]) -> float:
    """The probability above which a pixel is a sheet's end: the best pixel F1 on labelled
    validation samples."""
    import torch

    with torch.no_grad():
        p = torch.cat(
            [torch.sigmoid(model(torch.from_numpy(x[i : i + 32]))[:, 2]) for i in range(0, len(x), 32)]
        )
    p, t = p.numpy().ravel(), e.ravel() > 0.25
    best = (0.0, 0.5)
    for th in np.arange(0.05, 0.96, 0.05):
        pred = p > th
        tp = float(np.sum(pred & t))
        f1 = 2 * tp / max(1.0, float(pred.sum() + t.sum()))
        best = max(best, (f1, float(th)))
    return round(best[1], 2)


COLOUR_MIX = (
    "per sample: the relative change's channels mixed by Q diag(g), Q a random orthogonal "
    "3x3 matrix, g uniform in [0.6, 1.4]; flipped left-right and up-down with probability 1/2 each"
)


def mix_colours(
    x: NDArray[np.float32], y: NDArray[np.float32], e: NDArray[np.float32], rng: np.random.Generator
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """A batch (N, 3, h, w) of relative changes with each sample's colour channels mixed by
    a random orthogonal matrix and gains (``COLOUR_MIX``), and sample and targets (N, h, w)
    flipped alike. Another sensor's LEDs map a surface normal to other colours: an
    orthogonal mix keeps how much a pixel changed and scrambles only in which colours."""
    n = len(x)
    q, r = np.linalg.qr(rng.standard_normal((n, 3, 3)))
    q = q * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]  # Haar-distributed
    m = q * rng.uniform(0.6, 1.4, (n, 1, 3))
    xo = np.clip(np.einsum("nij,njhw->nihw", m, x), -5.0, 5.0).astype(np.float32)
    yo, eo = y.copy(), e.copy()
    for axis in (1, 2):  # rows, columns of (N, h, w)
        flip = rng.random(n) < 0.5
        xo[flip] = np.flip(xo[flip], axis + 1)
        yo[flip] = np.flip(yo[flip], axis)
        eo[flip] = np.flip(eo[flip], axis)
    return xo, yo, eo


def train_segmentation(
    data: Path | Sequence[Path],
    out: Path,
    arch: dict[str, Any] | None = None,
    input_mode: str = "relative",
    input_hw: Sequence[int] = (128, 160),
    epochs: int = 12,
    batch_size: int = 16,
    optimizer: str = "adam",
    lr: float | None = None,
    seed: int = 0,
    threads: int = 2,
    limit: int | None = None,
    init: Path | None = None,
    crop: int | None = None,
    colour_mix: bool = False,
    progress: Callable[[Iterable[Any]], Iterable[Any]] = lambda x: x,
) -> dict[str, Any]:
    """Train a segmentation-models-pytorch network (no pretrained weights: nothing is
    downloaded) with cross-entropy against soft (area-coverage) targets and export ONNX,
    card and weights. ``init``: a model (``.onnx`` with its card and ``.npz``) to fine-tune
    instead; its architecture and input are kept and, for a few real frames (fewer than 200,
    too few to re-estimate them), its batch-norm statistics frozen. Where the data labels
    the sheets' ends (``edges/``), the model learns them as a third output channel
    (cross-entropy inside the contact plus a soft Dice term) beside the contact; ``data``:
    one folder or several; ``crop``: the model looks at a window of this many sensor pixels
    around the contact (the centroid of the contact the first segmenter found), seen at
    ``input_hw``, so that the thin ends stay a few pixels wide; ``colour_mix``: each
    sample's change mixed across colour channels (:func:`mix_colours`) and flipped, so
    that the model cannot lean on which LED colour lights which side of a contact."""
    try:
        import torch
    except ImportError as exc:
        raise RotipbotError("training needs the extra: pip install -e '.[train]'") from exc
    torch.manual_seed(seed)
    np.random.seed(seed)
    torch.set_num_threads(threads)
    base: dict[str, Any] | None = None
    if init is not None:
        init_card = Path(init).with_suffix(".json")
        weights_file = Path(init).with_suffix(".npz")
        if not init_card.is_file() or not weights_file.is_file():
            raise ModelNotFoundError(
                f"cannot fine-tune {init}: it needs its card ({init_card.name}) and weights ({weights_file.name})"
            )
        base = read_card(init_card)
        given_hw = input_hw
        arch, (input_mode, input_hw) = base["smp"], _card_input(base)
        if crop is None and base.get("crop"):
            crop = int(base["crop"])
        elif crop is not None and not base.get("crop"):  # a frame model learning to look at windows
            input_hw = given_hw
    arch = dict(arch or DEFAULT_ARCH)
    if input_mode not in INPUTS:
        raise RotipbotError(f"input must be one of {INPUTS}, got {input_mode!r}")
    if colour_mix and input_mode != "relative":
        raise RotipbotError("colour mixing acts on the relative change: train it with input 'relative'")
    folders = [Path(data)] if isinstance(data, (str, os.PathLike)) else [Path(d) for d in data]
    if crop is not None:
        window_step(crop, input_hw)
    jitter = np.random.default_rng(seed + 1)
    parts = [load_split(d / "train", input_mode, input_hw, limit, crop, jitter) for d in folders]
    x, y, e = (np.concatenate([p[k] for p in parts]) for k in range(3))
    labelled = np.isfinite(e[:, 0, 0])
    # a model that finds edges keeps finding them when fine-tuned on frames without edge labels
    classes = 3 if labelled.any() or (base is not None and "edge" in base.get("classes", ())) else 2
    model = _build(arch, classes)
    if classes == 3:  # start from "no edge anywhere" (a prior of 2 %), not from a coin toss per pixel
        with torch.no_grad():
            model.segmentation_head[0].bias[2] = EDGE_PRIOR_LOGIT
    if init is not None:
        with np.load(Path(init).with_suffix(".npz")) as w:
            weights = {k: torch.from_numpy(w[k]) for k in w.files}
        state = model.state_dict()
        for k in [k for k in weights if k.startswith(HEAD) and weights[k].shape != state[k].shape]:
            grown = state[k].clone()  # a new output channel: the old ones start where they were
            grown[: len(weights[k])] = weights[k]
            weights[k] = grown
        missing = model.load_state_dict(weights, strict=False).unexpected_keys
        if missing:
            raise ModelNotFoundError(f"{init}: weights {missing[:3]} do not fit {arch}")
    if optimizer == "sgd-paper":
        opt = torch.optim.SGD(
            model.parameters(),
            lr=lr or PAPER_SGD["lr"],
            momentum=PAPER_SGD["momentum"],
            weight_decay=PAPER_SGD["weight_decay"],
        )
    elif optimizer == "adam":
        opt = torch.optim.Adam(model.parameters(), lr=lr or (3e-4 if init is not None else 1e-3))
    else:
        raise RotipbotError(f"optimizer must be 'adam' or 'sgd-paper', got {optimizer!r}")
    loss_fn = torch.nn.CrossEntropyLoss()
    edge_bce = torch.nn.BCEWithLogitsLoss(pos_weight=torch.tensor(EDGE_POS_WEIGHT), reduction="none")

    def edge_loss(logit: Any, target: Any, contact: Any) -> Any:
        """Cross-entropy inside the (widened) contact, where ends can be, plus a soft Dice
        term: over the whole frame the thin ends are too rare for cross-entropy alone to
        learn more than 'nowhere'."""
        region = torch.nn.functional.max_pool2d(contact[:, None], 5, stride=1, padding=2)[:, 0] > 0
        bce = (edge_bce(logit, target) * region).sum() / region.sum().clamp(min=1)
        p = torch.sigmoid(logit) * region
        dice = 1 - (2 * (p * target).sum() + 1) / (p.sum() + target.sum() + 1)
        return bce + dice

    rng = np.random.default_rng(seed)
    losses = []
    t0 = time.perf_counter()
    steps = [(e, i) for e in range(epochs) for i in range(0, len(x), batch_size)]
    order = np.arange(len(x))  # drawn afresh at each epoch's start
    schedule = (
        torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(1, len(steps)))
        if optimizer == "adam"
        else None
    )
    model.train()
    freeze = init is not None and len(x) < 200
    if freeze:
        for m in model.modules():
            if isinstance(m, torch.nn.modules.batchnorm._BatchNorm):
                m.eval()
    for _epoch, i in progress(steps):
        if i == 0:
            order = rng.permutation(len(x))
        idx = order[i : i + batch_size]
        if len(idx) < 2 and not freeze:  # batch norm needs two samples
            continue
        xi, yi, ei = x[idx], y[idx], e[idx]
        if colour_mix:
            xi, yi, ei = mix_colours(xi, yi, ei, rng)
        xb, share = torch.from_numpy(xi), torch.from_numpy(yi)
        yb = torch.stack([1 - share, share], 1)  # class probabilities per pixel
        opt.zero_grad()
        out_b = model(xb)
        loss = loss_fn(out_b[:, :2], yb)
        lab = labelled[idx]
        if classes == 3 and lab.any():
            sel = torch.from_numpy(np.flatnonzero(lab))
            loss = loss + edge_loss(out_b[sel, 2], torch.from_numpy(ei[lab]), share[sel])
        loss.backward()
        opt.step()
        if schedule is not None:
            schedule.step()
        losses.append(loss.item())
    train_s = time.perf_counter() - t0
    model.eval()
    h, w = int(input_hw[0]), int(input_hw[1])
    out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(
        out,
        lambda p: torch.onnx.export(
            model,
            torch.zeros(1, 3, h, w),
            str(p),
            input_names=["image"],
            output_names=["logits"],
            opset_version=17,
            dynamo=False,
        ),
    )
    edge_threshold = None
    if classes == 3:
        vals = [
            load_split(d / "val", input_mode, input_hw, crop=crop)
            for d in folders
            if (d / "val" / "edges").is_dir()
        ]
        vx, ve = (np.concatenate([v[k] for v in vals]) for k in (0, 2)) if vals else (x, e)
        keep = np.isfinite(ve[:, 0, 0])
        edge_threshold = (
            _edge_threshold(model, vx[keep], ve[keep]) if keep.any() else (base or {}).get("edge_threshold")
        )
    probe = torch.from_numpy(x[:1])
    with torch.no_grad():
        ref = model(probe).numpy()
    used = _used_weights(model, probe)
    write_atomic(out.with_suffix(".npz"), lambda p: np.savez_compressed(p, **used))  # type: ignore[arg-type]
    import onnxruntime as ort

    got = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"]).run(
        None, {"image": probe.numpy()}
    )[0]
    card = {
        "onnx_max_abs_diff": float(np.abs(ref - got).max()),  # the exported graph computes what torch does
        "architecture": arch["arch"],
        "encoder": arch["encoder_name"],
        "smp": arch,
        "encoder_weights": None,
        "input": input_mode,
        "input_hw": [h, w],
        "image_shape": [480, 640],
        "crop": crop,
        "classes": ["background", "contact", "edge"][:classes],
        "edge_threshold": edge_threshold,
        "edge_labels": int(labelled.sum()),
        "normalisation": "5 (I - R) / (R + 16), R the no-contact frame"
        if input_mode == "relative"
        else "ImageNet mean/std on RGB 0-255",
        "optimizer": optimizer,
        "lr": opt.param_groups[0]["initial_lr"] if schedule is not None else opt.param_groups[0]["lr"],
        "schedule": "cosine" if schedule is not None else "constant",
        "epochs": epochs,
        "batch_size": batch_size,
        "augment": COLOUR_MIX if colour_mix else None,
        "targets": "soft (area coverage)"
        + (
            "; edges: cross-entropy inside the contact (pos_weight %g) + soft Dice" % EDGE_POS_WEIGHT
            if classes == 3
            else ""
        ),
        "seed": seed,
        "train_images": len(x),
        "train_seconds": train_s,
        "loss_first": losses[0] if losses else None,
        "loss_last": losses[-1] if losses else None,
        "data": ", ".join(str(d) for d in folders),
        "init": None
        if init is None
        else {
            "model": str(init),
            "trained_on": base.get("data") if base else None,
            "batch_norm": "frozen" if freeze else "trained",
        },
        "weights": out.with_suffix(".npz").name,
    }
    write_json(out.with_suffix(".json"), card)
    return {**card, "losses": losses}
