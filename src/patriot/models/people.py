"""The people detector: a centre-point network ("Objects as Points", Zhou et al. 2019) made for deck
crew 6–50 px tall, run on the whole frame at 960 px wide; the same pass finds the support equipment
(tow tractors, fuel trucks, spotting dollies, 5–60 px tall there) where its checkpoint has those
classes: one heatmap channel per class, the box head shared, as CenterNet does for COCO's 80.

Why not torchvision's Faster R-CNN (:mod:`patriot.models.detector`): its MobileNetV3-FPN has feature
maps at strides 16 and 32 only and sees a 1920×1080 frame at 512–640 px, so a crew member is 3–10 px
tall in its input, a fraction of one stride-16 cell: its anchors and RoI pooling never resolve him
(recall 0 % at the pipelines' score, 0–14 % even on 3×3 tiles). Here a person is a peak in a
heatmap at stride 4 on the frame at 960×540, where he is 6–25 px tall: one to six cells, each
cell's box regressed directly (no anchors to match a 5 px wide box, no RoI pooling, no proposal
stage), and the frame goes in whole, so there are no tiles to stitch and the cost is one
backbone pass.

Network: a small timm backbone built from scratch (``timm.create_model(..., pretrained=False,
features_only=True)``: nothing is downloaded) gives features at strides 4, 8 and 16; an FPN-style
top-down neck (1×1 laterals, nearest upsampling, sums) brings them to stride 4; two heads (3×3 conv,
ReLU, 1×1 conv) give the centre heatmap logits (one channel per class of ``PeopleConfig.classes``,
the first ``person``) and the box (4 channels: log width, log height in input pixels, sub-cell
offset x, y in cells), shared by every class.

Coordinates: an input pixel x (centre at integer x, SPEC 1) lies at the continuous cell coordinate
u = (x + 0.5) / stride; cell k spans [k, k + 1); a centre's cell is ⌊u⌋ and its offset u − ⌊u⌋.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
import timm
import torch
import torch.nn.functional as F
from torch import nn

from patriot.data.crops import apply_affine, image_to_tensor_layout, invert_affine, resize_image
from patriot.data.people import PERSON
from patriot.records import Detections

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True)
class PeopleConfig:
    """What builds the people detector (stored in its checkpoint). Sizes in pixels of the network
    input; ``input_width``: frames are scaled to this width (aspect kept) and padded to a multiple
    of 32; ``train_crop``: the side of the square training windows; ``score_threshold``: the
    heatmap peak a detection needs (set from validation at the end of training); ``classes``: the
    heatmap's channels in order (a checkpoint without the field is the people-only detector);
    ``class_score_thresholds``: one threshold per class, each set from validation (empty: every
    class at ``score_threshold``)."""

    backbone: str = "regnetx_002"
    input_width: int = 960
    stride: int = 4
    neck_channels: int = 64
    head_channels: int = 48
    train_crop: int = 256
    score_threshold: float = 0.3
    max_detections: int = 100
    min_overlap: float = 0.7  # CenterNet's Gaussian radius rule (a box within it keeps IoU ≥ this)
    classes: tuple[str, ...] = (PERSON,)
    class_score_thresholds: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not self.classes or len(set(self.classes)) != len(self.classes):
            raise ValueError(f"classes {self.classes!r}: at least one, each once")
        if self.class_score_thresholds and len(self.class_score_thresholds) != len(self.classes):
            raise ValueError(
                f"{len(self.class_score_thresholds)} class score thresholds for {len(self.classes)} classes"
            )

    def thresholds(self) -> tuple[float, ...]:
        """The score each class's peaks need, in ``classes`` order."""
        if self.class_score_thresholds:
            return tuple(float(t) for t in self.class_score_thresholds)
        return (float(self.score_threshold),) * len(self.classes)

    def to_json(self) -> dict:
        data = asdict(self)
        data["classes"] = list(self.classes)
        data["class_score_thresholds"] = list(self.class_score_thresholds)
        return data

    @classmethod
    def from_json(cls, data: dict) -> PeopleConfig:
        values = dict(data)
        for key in ("classes", "class_score_thresholds"):
            if key in values:
                values[key] = tuple(values[key])
        return cls(**values)


class PeopleNet(nn.Module):
    """(B, 3, H, W) RGB in [0, 1], H and W multiples of 32 → {"heatmap": (B, C, H/4, W/4) logits
    for the C ``config.classes``,
    "box": (B, 4, H/4, W/4): log w, log h (input px), offset x, y (cells)}."""

    def __init__(self, config: PeopleConfig):
        super().__init__()
        self.config = config
        self.backbone = timm.create_model(
            config.backbone, pretrained=False, features_only=True, out_indices=(1, 2, 3)
        )
        reductions = self.backbone.feature_info.reduction()
        if reductions[0] != config.stride:
            raise ValueError(f"{config.backbone}: first feature stride {reductions[0]}, not {config.stride}")
        channels = self.backbone.feature_info.channels()
        width = config.neck_channels
        self.laterals = nn.ModuleList(nn.Conv2d(c, width, 1) for c in channels)
        self.smooth = nn.Sequential(
            nn.Conv2d(width, width, 3, padding=1, bias=False), nn.BatchNorm2d(width), nn.ReLU(inplace=True)
        )
        self.heatmap = _head(width, config.head_channels, len(config.classes))
        self.box = _head(width, config.head_channels, 4)
        # focal-loss start (Lin et al. 2017): every cell an object of a class with probability 0.1
        nn.init.constant_(self.heatmap[-1].bias, -math.log((1 - 0.1) / 0.1))
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        features = self.backbone((images - self.mean) / self.std)
        merged = self.laterals[-1](features[-1])
        for lateral, feature in zip(self.laterals[-2::-1], features[-2::-1], strict=True):
            merged = lateral(feature) + F.interpolate(merged, size=feature.shape[-2:], mode="nearest")
        merged = self.smooth(merged)
        return {"heatmap": self.heatmap(merged), "box": self.box(merged)}


def _head(channels: int, hidden: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(channels, hidden, 3, padding=1), nn.ReLU(inplace=True), nn.Conv2d(hidden, outputs, 1)
    )


def build_people_detector(config: PeopleConfig) -> PeopleNet:
    """A randomly initialised :class:`PeopleNet`."""
    return PeopleNet(config)


@dataclass(frozen=True)
class PeakBoxes:
    """Decoded detections of one image: ``boxes`` (n, 4) [x0, y0, x1, y1] in network-input pixels,
    ``scores`` (n,) heatmap peaks in [0, 1], best first, ``classes`` (n,) int heatmap channel of
    each (an index into ``PeopleConfig.classes``)."""

    boxes: np.ndarray
    scores: np.ndarray
    classes: np.ndarray


def decode_people(
    heatmap_logits: torch.Tensor,
    box: torch.Tensor,
    stride: int,
    score_threshold: float | Sequence[float],
    max_detections: int,
) -> list[PeakBoxes]:
    """CenterNet decoding: each class channel's local maxima (3×3 max pooling keeps a cell equal to
    its neighbourhood's maximum in that channel, the paper's stand-in for NMS) with a score at
    least that class's ``score_threshold`` (one float for all, or one per channel), the
    ``max_detections`` best over all channels, each a box of the regressed size around
    (cell + offset) · stride.

    heatmap_logits: (B, C, h, w); box: (B, 4, h, w) as :class:`PeopleNet` gives them."""
    scores = torch.sigmoid(heatmap_logits.float())
    peaks = scores * (F.max_pool2d(scores, 3, stride=1, padding=1) == scores)
    batch, channels, height, width = scores.shape
    thresholds = torch.as_tensor(
        [float(score_threshold)] * channels
        if isinstance(score_threshold, (int, float))
        else [float(t) for t in score_threshold],
        dtype=scores.dtype,
        device=scores.device,
    )
    if len(thresholds) != channels:
        raise ValueError(f"{len(thresholds)} score thresholds for {channels} heatmap channels")
    flat = peaks.reshape(batch, -1)
    k = min(max_detections, flat.shape[1])
    top_scores, top_index = flat.topk(k, dim=1)
    out = []
    for b in range(batch):
        channel = top_index[b] // (height * width)
        keep = top_scores[b] >= thresholds[channel]
        index = top_index[b][keep] % (height * width)
        rows, columns = index // width, index % width
        values = box[b].float().reshape(4, -1)[:, index]
        cx = (columns.float() + values[2]) * stride - 0.5
        cy = (rows.float() + values[3]) * stride - 0.5
        w, h = values[0].clamp(max=8.0).exp(), values[1].clamp(max=8.0).exp()
        boxes = torch.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], dim=1)
        out.append(
            PeakBoxes(
                boxes.cpu().numpy().astype(float),
                top_scores[b][keep].cpu().numpy().astype(float),
                channel[keep].cpu().numpy().astype(int),
            )
        )
    return out


def input_geometry(width: int, height: int, input_width: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """A frame of ``width × height`` → (resized (W, H), padded (W, H)): scaled to ``input_width``
    (aspect kept), padded right and bottom to multiples of 32."""
    scale = input_width / width
    resized = (input_width, max(1, round(height * scale)))
    padded = (math.ceil(resized[0] / 32) * 32, math.ceil(resized[1] / 32) * 32)
    return resized, padded


def frame_tensor(image_bgr: np.ndarray, input_width: int) -> tuple[np.ndarray, np.ndarray]:
    """A BGR uint8 frame → (network input (3, H, W) float RGB, padded with mid-grey; the (2, 3)
    affine from the frame's pixels to the input's)."""
    resized_size, padded_size = input_geometry(image_bgr.shape[1], image_bgr.shape[0], input_width)
    resized, affine = resize_image(image_bgr, resized_size)
    canvas = np.full((padded_size[1], padded_size[0], 3), 127, dtype=np.uint8)
    canvas[: resized.shape[0], : resized.shape[1]] = resized
    return image_to_tensor_layout(canvas), affine


@torch.no_grad()
def detect_people(
    model: PeopleNet,
    config: PeopleConfig,
    images_bgr: dict[str, np.ndarray],
    device: torch.device | str = "cpu",
    score_threshold: float | Sequence[float] | None = None,
) -> dict[str, Detections]:
    """People (and the checkpoint's other classes) in each camera's BGR uint8 frame →
    :class:`Detections` per camera, class names from ``config.classes``, boxes in the frame's
    pixels. ``score_threshold``: one for every class or one per class (default
    ``config.thresholds()``). Frames of one size go through in one batch."""
    model.eval()
    threshold = config.thresholds() if score_threshold is None else score_threshold
    result: dict[str, Detections] = {}
    by_size: dict[tuple[int, ...], list[str]] = {}
    for name, image in images_bgr.items():
        by_size.setdefault(image.shape, []).append(name)
    for names in by_size.values():
        prepared = [frame_tensor(images_bgr[name], config.input_width) for name in names]
        batch = torch.from_numpy(np.stack([p[0] for p in prepared])).to(device)
        outputs = model(batch)
        decoded = decode_people(
            outputs["heatmap"], outputs["box"], config.stride, threshold, config.max_detections
        )
        for name, (_, affine), found in zip(names, prepared, decoded, strict=True):
            boxes = apply_affine(invert_affine(affine), found.boxes.reshape(-1, 2, 2)).reshape(-1, 4)
            names_found = [config.classes[c] for c in found.classes]
            result[name] = Detections(name, boxes, found.scores, names_found)
    return {name: result[name] for name in images_bgr}
