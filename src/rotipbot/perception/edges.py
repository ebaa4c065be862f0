"""Sheet edge and corner detection on tactile images (paper Sec. IV-C): YOLO11, run with onnxruntime.

Training needs the optional extra ``rotipbot[train]`` (ultralytics, torch) and runs fully
offline: ultralytics is pointed at a private config folder holding the font it wants and
told not to reach the network or install packages. Using a trained detector needs only
onnxruntime; each model is an ``.onnx`` file with a ``.json`` card beside it.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from rotipbot._atomic import write_atomic, write_json
from rotipbot.exceptions import InvalidInputError, RotipbotError
from rotipbot.perception.learned import (
    ModelNotFoundError,
    OnnxSegmenter,
    read_card,
    relative_image,
    shipped_model,
)
from rotipbot.perception.segmentation import check_image
from rotipbot.perception.window import contact_centre, crop_window

CLASSES = ("edge", "corner")


def shipped_detector() -> Path | None:
    p = Path(__file__).parent / "models" / "edges.onnx"
    return p if p.is_file() else None


@dataclass(frozen=True)
class Detection:
    box: tuple[float, float, float, float]  # x1, y1, x2, y2 in sensor-image pixels
    score: float
    cls: int

    @property
    def centre(self) -> tuple[float, float]:
        return ((self.box[0] + self.box[2]) / 2, (self.box[1] + self.box[3]) / 2)


def edge_centres(
    prob: NDArray[np.floating],
    contact: NDArray[np.bool_],
    threshold: float,
    min_pixels: int = 2,
) -> NDArray[np.float64]:
    """Centres (u, v, sensor pixels) of the sheet ends a segmenter marked: its per-pixel
    edge probability (at the network's resolution) above ``threshold`` inside the contact,
    one centre per connected stretch (the middle of its bounding box, as for the boxes the
    sheets' geometry gives, :func:`~rotipbot.tactile.render.sheet_boxes`)."""
    h, w = prob.shape
    H, W = contact.shape
    inside = cv2.resize(contact.astype(np.uint8), (w, h), interpolation=cv2.INTER_AREA) > 0
    inside = cv2.dilate(inside.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    n, _labels, stats, _ = cv2.connectedComponentsWithStats(((prob > threshold) & inside).astype(np.uint8))
    sx, sy = W / w, H / h
    out = [
        ((x + bw / 2) * sx - 0.5, (y + bh / 2) * sy - 0.5)
        for x, y, bw, bh, area in stats[1:n]
        if area >= min_pixels
    ]
    return np.array(out, np.float64).reshape(-1, 2)


DETECTOR_CONF = 0.25  # the score a detection must reach by default


def check_score(value: float, name: str) -> float:
    """A detector's score threshold, refused by ``name`` outside (0, 1) or when NaN."""
    if not 0.0 < value < 1.0:
        raise InvalidInputError(f"{name} is a detector score in (0, 1), got {value}")
    return value


DETECTOR_INPUT_TEXT = {
    "rgb": "RGB",
    "relative": "the change against the no-contact frame (perception.learned.relative_image)",
}
DETECTOR_INPUTS = tuple(DETECTOR_INPUT_TEXT)  # what a detector's card says it sees (rgb when it does not say)


def check_detector_input(mode: str, what: str = "input_mode") -> str:
    if mode not in DETECTOR_INPUTS:
        raise InvalidInputError(f"{what}: unknown detector input {mode!r}; expected one of {DETECTOR_INPUTS}")
    return mode


CROP = 320  # px: the window around the contact the detector sees, at the sensor's full resolution


def letterbox(image: NDArray[np.uint8], size: int) -> tuple[NDArray[np.float32], float, tuple[int, int]]:
    """Scale into a ``size`` square with grey padding, as ultralytics trains; returns the
    network input and the scale and padding that map detections back."""
    h, w = image.shape[:2]
    r = size / max(h, w)
    nh, nw = int(round(h * r)), int(round(w * r))
    top, left = (size - nh) // 2, (size - nw) // 2
    canvas = np.full((size, size, 3), 114, np.uint8)
    canvas[top : top + nh, left : left + nw] = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_LINEAR)
    return (canvas.astype(np.float32) / 255.0).transpose(2, 0, 1)[None], r, (left, top)


def decode(
    raw: NDArray[np.float32], scale: float, pad: tuple[float, float], conf: float, iou: float
) -> list[Detection]:
    """YOLO11 head output (1, 4 + classes, anchors) -> boxes after per-class NMS."""
    p = raw[0].T
    scores = p[:, 4:]
    cls = scores.argmax(1)
    best = scores[np.arange(len(p)), cls]
    keep = best >= conf
    p, cls, best = p[keep], cls[keep], best[keep]
    if not len(p):
        return []
    cx, cy, bw, bh = (
        (p[:, 0] - pad[0]) / scale,
        (p[:, 1] - pad[1]) / scale,
        p[:, 2] / scale,
        p[:, 3] / scale,
    )
    xywh = np.stack([cx - bw / 2, cy - bh / 2, bw, bh], 1)
    out = []
    for c in np.unique(cls):
        idx = np.flatnonzero(cls == c)
        for k in np.array(cv2.dnn.NMSBoxes(xywh[idx].tolist(), best[idx].tolist(), conf, iou)).reshape(-1):
            x, y, w, h = xywh[idx[k]]
            out.append(
                Detection((float(x), float(y), float(x + w), float(y + h)), float(best[idx[k]]), int(c))
            )
    return sorted(out, key=lambda d: -d.score)


class OnnxEdgeDetector:
    """Edges and corners in a tactile image; ``conf`` is the score a detection must reach."""

    def __init__(
        self,
        path: str | os.PathLike[str] | None = None,
        conf: float | None = None,
        iou: float = 0.6,
        threads: int = 2,
    ) -> None:
        p = Path(path) if path is not None else shipped_detector()
        if p is None or not p.is_file() or not p.with_suffix(".json").is_file():
            raise ModelNotFoundError(
                f"no edge detector at {p} (with its .json card); create one with `rotipbot train edges`"
            )
        import onnxruntime as ort

        self.card = read_card(p.with_suffix(".json"))
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.add_session_config_entry(
            "session.intra_op.allow_spinning", "0"
        )  # idle threads must not spin: two models and the physics share the cores
        opts.inter_op_num_threads = 1
        self.session = ort.InferenceSession(str(p), opts, providers=["CPUExecutionProvider"])
        self.input_name = self.session.get_inputs()[0].name
        self.size = int(self.card["imgsz"])
        self.shape = tuple(self.card["image_shape"])
        self.conf, self.iou = DETECTOR_CONF if conf is None else check_score(conf, "conf"), iou
        self.input_mode = check_detector_input(str(self.card.get("input_mode", "rgb")), p.name)

    @property
    def needs_reference(self) -> bool:
        return self.input_mode == "relative"

    def __call__(
        self,
        image: NDArray[np.uint8],
        centre: tuple[float, float] | None = None,
        conf: float | None = None,
        reference: NDArray[np.uint8] | None = None,
    ) -> list[Detection]:
        """Detections in sensor-image pixels; ``centre``: where the contact is (e.g. the
        centroid of the segmented contact), for detectors trained on contact windows;
        ``reference``: the sensor's no-contact frame, for ``relative`` detectors."""
        img = check_image(image, self.shape)
        if self.needs_reference:
            if reference is None:
                raise InvalidInputError(
                    "this detector compares each frame with the sensor's no-contact frame: give the reference (TactileFrame.reference)"
                )
            ref = check_image(reference, self.shape)
        if self.card.get("crop"):
            if centre is None:
                raise ValueError("this detector looks at a window around the contact: pass centre=(u, v)")
            win, (x0, y0) = crop_window(img, centre, int(self.card["crop"]))
            if self.needs_reference:
                win = relative_image(win, crop_window(ref, centre, int(self.card["crop"]))[0])
            x, r, pad = letterbox(win, self.size)
            shift = (pad[0] - x0 * r, pad[1] - y0 * r)  # map back to the full image
        else:
            x, r, pad = letterbox(relative_image(img, ref) if self.needs_reference else img, self.size)
            shift = (float(pad[0]), float(pad[1]))
        raw = self.session.run(None, {self.input_name: x})[0]
        return decode(raw, r, shift, self.conf if conf is None else conf, self.iou)


class ContactEdgeDetector:
    """Segment the contact, then detect edges in a window around it: the pipeline a RoTip
    runs on every frame of one sensor (``reference``: its no-contact frame)."""

    def __init__(
        self, detector: OnnxEdgeDetector, segmenter: OnnxSegmenter, reference: NDArray[np.uint8] | None
    ) -> None:
        self.detector, self.segmenter, self.reference = detector, segmenter, reference
        self.card, self.conf = detector.card, detector.conf

    def __call__(self, image: NDArray[np.uint8], conf: float | None = None) -> list[Detection]:
        centre = contact_centre(self.segmenter(image, self.reference))
        return self.detector(image, centre, conf=conf, reference=self.reference)


def load_detector(
    path: str | os.PathLike[str] | None = None, reference: NDArray[np.uint8] | None = None
) -> OnnxEdgeDetector | ContactEdgeDetector:
    """The shipped (or given) detector as a RoTip runs it: behind the shipped segmenter when
    it looks at a window around the contact (``reference``: the sensor's no-contact frame,
    which the shipped segmenter compares against)."""
    det = OnnxEdgeDetector(path)
    if not det.card.get("crop"):
        return det
    seg = shipped_model()
    if seg is None:
        raise ModelNotFoundError(
            "the edge detector needs the contact segmenter: train one with `rotipbot train segmentation`"
        )
    return ContactEdgeDetector(det, OnnxSegmenter(seg), reference)


def _read_rgb(path: Path) -> NDArray[np.uint8]:
    img = cv2.imread(str(path))
    if img is None:
        raise RotipbotError(f"cannot read image {path}")
    return np.asarray(img[:, :, ::-1], np.uint8).copy()


def _offline_env(workdir: Path) -> None:
    """Everything ultralytics would fetch at run time, provided locally (no network here)."""
    cfg = workdir / "yolo_config"
    (cfg / "Ultralytics").mkdir(parents=True, exist_ok=True)
    import matplotlib

    font = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"
    for name in ("Arial.ttf", "Arial.Unicode.ttf"):
        if not (cfg / "Ultralytics" / name).exists():
            shutil.copy(font, cfg / "Ultralytics" / name)
    os.environ.update(
        {
            "YOLO_CONFIG_DIR": str(cfg),
            "YOLO_OFFLINE": "1",
            "YOLO_AUTOINSTALL": "False",
            "YOLO_VERBOSE": "True",
        }
    )


def yolo_from_onnx(onnx_path: Path, out: Path, calibration_images: list[Path]) -> Path:
    """A trainable YOLO11n checkpoint (``.pt``) that computes what a shipped detector's ONNX
    file computes, so that a detector can be fine-tuned when only its ONNX file was kept.

    The export fused each convolution with its batch norm; here every fused convolution is
    split again into the convolution and a batch norm whose statistics are measured on
    ``calibration_images`` and whose affine part undoes them: in eval mode the network is
    the exported one, in training mode (batch statistics) it starts close to it.
    """
    import onnx
    import torch
    from onnx import numpy_helper
    from ultralytics import YOLO
    from ultralytics.nn.modules.conv import Conv
    from ultralytics.nn.tasks import DetectionModel

    weights = {
        i.name: torch.from_numpy(numpy_helper.to_array(i).copy())
        for i in onnx.load(str(onnx_path)).graph.initializer
    }
    model = DetectionModel("yolo11n.yaml", nc=len(CLASSES), verbose=False)
    model.names = dict(enumerate(CLASSES))
    convs = {n: m for n, m in model.named_modules() if isinstance(m, Conv)}
    state = model.state_dict()
    with torch.no_grad():
        for name, tensor in weights.items():
            owner = name.rsplit(".", 2)[0]
            if owner in convs:  # a fused Conv+BN: weight and bias
                conv = convs[owner]
                if name.endswith("conv.weight"):
                    conv.conv.weight.copy_(tensor)
                else:
                    conv.bn.weight.fill_(1.0)
                    conv.bn.bias.copy_(tensor)
                    conv.bn.running_mean.zero_()
                    conv.bn.running_var.fill_(1.0 - conv.bn.eps)
            elif name in state:
                state[name].copy_(tensor)
            else:
                raise RotipbotError(f"{onnx_path}: initializer {name} has no place in YOLO11n")
        # measure each batch norm's input on real frames, then make it normalise and restore them
        stats: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}
        hooks = [
            c.bn.register_forward_hook(
                lambda mod, inp, _o, n=n: stats.__setitem__(
                    n, (inp[0].mean((0, 2, 3)), inp[0].var((0, 2, 3)))
                )
            )
            for n, c in convs.items()
        ]
        batch = torch.cat([torch.from_numpy(letterbox(_read_rgb(p), 320)[0]) for p in calibration_images])
        model.eval()
        model(batch)
        for h in hooks:
            h.remove()
        for n, c in convs.items():
            mean, var = stats[n]
            c.bn.running_mean.copy_(mean)
            c.bn.running_var.copy_(var)
            c.bn.bias.copy_(c.bn.bias + mean)
            c.bn.weight.copy_(torch.sqrt(var + c.bn.eps))
    yolo = YOLO("yolo11n.yaml")
    yolo.model = model
    out.parent.mkdir(parents=True, exist_ok=True)
    yolo.save(str(out))
    return out


def train_edges(
    data: Path,
    out: Path,
    epochs: int = 30,
    imgsz: int = 320,
    batch: int = 16,
    seed: int = 0,
    workdir: Path = Path("results/train/edges"),
    fraction: float = 1.0,
    init: Path | None = None,
    warmup_epochs: float = 3.0,
) -> dict[str, Any]:
    """Train YOLO11n from ``yolo11n.yaml`` (no pretrained weights) or go on from the weights
    of an earlier run of this command (``init``: its ``.pt``, or a detector's ``.onnx``
    such as the shipped one), export ONNX + card."""
    if not (data / "data.yaml").is_file():
        raise RotipbotError(f"no YOLO dataset at {data}: write one with `rotipbot data edges`")
    workdir = workdir.resolve()
    _offline_env(workdir)
    try:
        from ultralytics import YOLO
    except ImportError as exc:
        raise RotipbotError("training needs the extra: pip install -e '.[train]' (ultralytics)") from exc
    manifest = data / "manifest.json"
    input_mode = json.loads(manifest.read_text()).get("input_mode", "rgb") if manifest.is_file() else "rgb"
    t0 = time.perf_counter()
    if init is not None:
        if not init.is_file():
            raise RotipbotError(f"no weights at {init} to go on from")
        start = workdir / "init.pt"  # the run folder is rewritten while training
        if init.suffix == ".onnx":  # a shipped detector: rebuilt as a trainable checkpoint
            yolo_from_onnx(init, start, sorted((data / "images" / "train").glob("*.png"))[::25][:32])
        else:
            shutil.copy(init, start)
        model = YOLO(str(start))
    else:
        model = YOLO("yolo11n.yaml")
    model.train(
        data=str((data / "data.yaml").resolve()),
        epochs=epochs,
        imgsz=imgsz,
        batch=batch,
        seed=seed,
        deterministic=True,
        device="cpu",
        workers=0,
        project=str(workdir),
        name="run",
        exist_ok=True,
        pretrained=init is not None,
        amp=False,
        plots=False,
        verbose=True,
        fraction=fraction,
        warmup_epochs=warmup_epochs,
        fliplr=0.5,
        flipud=0.5,
        mosaic=0.5,
        hsv_h=0.0,
        degrees=0.0,
        val=True,
    )
    train_s = time.perf_counter() - t0
    best = workdir / "run" / "weights" / "best.pt"
    exported = Path(
        YOLO(str(best)).export(format="onnx", imgsz=imgsz, simplify=False, dynamic=False, opset=17)
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(out, lambda p: None if shutil.copy(exported, p) else None)
    card = {
        "architecture": "YOLO11n (ultralytics, from yolo11n.yaml, no pretrained weights)",
        "classes": list(CLASSES),
        "imgsz": imgsz,
        "image_shape": [480, 640],
        "crop": CROP,
        "input_mode": input_mode,
        "input": f"{DETECTOR_INPUT_TEXT[input_mode]} 0-1, a {CROP} px window around the contact centroid, grey 114 padding",
        "epochs": epochs,
        "batch": batch,
        "seed": seed,
        "fraction": fraction,
        "warmup_epochs": warmup_epochs,
        "train_seconds": train_s,
        "data": str(data),
        "init": None if init is None else str(init),
    }
    write_json(out.with_suffix(".json"), card)
    return card
