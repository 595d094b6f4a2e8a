"""Training windows and targets for the people detector (:mod:`patriot.models.people`).

A sample is a square window of ``train_crop`` px cut from the frame scaled to the network's input
width (then zoomed by the augmentation's scale and mirrored), centred most of the time near an
object of the detector's classes (a class drawn evenly among those the frame shows, then one of its
boxes, so that the rarer vehicles are seen as often as the crew), else anywhere (the deck, the
aircraft and anything of another class are the negatives). The network is fully convolutional: it
runs on whole frames.

Targets (CenterNet, "Objects as Points"): each box centre is a Gaussian peak on its class's channel
of a stride-4 heatmap, its radius from the box size by CenterNet's rule (``gaussian_radius``, min IoU 0.7); the box
head learns, at the peak's cell only, log width and log height (input px) and the centre's sub-cell
offset.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
import torch
from torch.utils.data import Dataset

from patriot.data.augment import Augmentation, sample_rng
from patriot.data.coco_dataset import CocoSet, xywh_to_xyxy
from patriot.data.crops import apply_affine, crop_affine, image_to_tensor_layout, warp_crop

MAX_PEOPLE = 64  # box targets per window (a window holds far fewer)
PERSON = "person"  # the people class's name in datasets and detections


class WindowGeometry(Protocol):
    """What the training windows are cut by (:class:`patriot.models.people.PeopleConfig` is one):
    ``train_crop`` px square windows of frames scaled to ``input_width`` px wide, targets on
    ``stride`` px cells, CenterNet's Gaussian radius keeping IoU ≥ ``min_overlap``, one heatmap
    channel per name of ``classes``."""

    train_crop: int
    input_width: int
    stride: int
    min_overlap: float
    classes: tuple[str, ...]


PERSON_CENTRED = 0.8  # share of windows centred near an object of the classes (when the frame has one)
MIN_VISIBLE = 0.5  # a box cut by the window edge is learnt when at least this share of it is inside


def gaussian_radius(height: float, width: float, min_overlap: float = 0.7) -> float:
    """The Gaussian's radius (cells) around a centre of a box ``height × width`` (cells), as
    CenterNet's reference code computes it (CornerNet's ``gaussian_radius``: the smallest of three
    quadratics' roots in corner-shift cases, each root taken as (b + √(b² − 4ac)) / 2 as published,
    so the radius is smaller than the exact IoU bound; small people get 0–1 cells)."""
    a1, b1 = 1.0, height + width
    c1 = width * height * (1 - min_overlap) / (1 + min_overlap)
    r1 = (b1 + math.sqrt(b1**2 - 4 * a1 * c1)) / 2
    a2, b2 = 4.0, 2 * (height + width)
    c2 = (1 - min_overlap) * width * height
    r2 = (b2 + math.sqrt(b2**2 - 4 * a2 * c2)) / 2
    a3, b3 = 4 * min_overlap, -2 * min_overlap * (height + width)
    c3 = (min_overlap - 1) * width * height
    r3 = (b3 + math.sqrt(b3**2 - 4 * a3 * c3)) / 2
    return min(r1, r2, r3)


def draw_gaussian(heatmap: np.ndarray, cell: tuple[int, int], radius: int) -> None:
    """Raise ``heatmap`` (h, w) to a Gaussian of σ = (2·radius + 1) / 6 cells peaking at 1 on
    ``cell`` (column, row), in place (the maximum where peaks overlap, as CenterNet does)."""
    sigma = (2 * radius + 1) / 6.0
    offsets = np.arange(-radius, radius + 1)
    kernel = np.exp(-(offsets[None, :] ** 2 + offsets[:, None] ** 2) / (2 * sigma**2))
    column, row = cell
    height, width = heatmap.shape
    x0, x1 = max(0, column - radius), min(width, column + radius + 1)
    y0, y1 = max(0, row - radius), min(height, row + radius + 1)
    if x0 >= x1 or y0 >= y1:
        return
    patch = kernel[y0 - row + radius : y1 - row + radius, x0 - column + radius : x1 - column + radius]
    np.maximum(heatmap[y0:y1, x0:x1], patch, out=heatmap[y0:y1, x0:x1])


def centre_targets(
    boxes: np.ndarray,
    output_size: tuple[int, int],
    stride: int,
    min_overlap: float,
    labels: np.ndarray | None = None,
    num_classes: int = 1,
) -> dict[str, np.ndarray]:
    """Targets of one window from its boxes (n, 4) [x0, y0, x1, y1] in input px and their class
    ``labels`` (n,) heatmap channels (default all 0): "heatmap" (num_classes, h, w), "index"
    (MAX_PEOPLE,) flat cell index, "box" (MAX_PEOPLE, 4) log w, log h, offset x, y, "mask"
    (MAX_PEOPLE,) 1 where a target is set. ``output_size`` is (w, h) in cells."""
    width, height = output_size
    boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
    labels = np.zeros(len(boxes), dtype=int) if labels is None else np.asarray(labels, dtype=int)
    heatmap = np.zeros((num_classes, height, width), dtype=np.float32)
    index = np.zeros(MAX_PEOPLE, dtype=np.int64)
    box = np.zeros((MAX_PEOPLE, 4), dtype=np.float32)
    mask = np.zeros(MAX_PEOPLE, dtype=np.float32)
    for k, ((x0, y0, x1, y1), label) in enumerate(zip(boxes[:MAX_PEOPLE], labels, strict=False)):
        u, v = ((x0 + x1) / 2 + 0.5) / stride, ((y0 + y1) / 2 + 0.5) / stride
        column, row = math.floor(u), math.floor(v)
        if not (0 <= column < width and 0 <= row < height):
            continue
        w, h = max(x1 - x0, 1.0), max(y1 - y0, 1.0)
        radius = max(0, int(gaussian_radius(h / stride, w / stride, min_overlap)))
        draw_gaussian(heatmap[label], (column, row), radius)
        index[k] = row * width + column
        box[k] = (math.log(w), math.log(h), u - column, v - row)
        mask[k] = 1.0
    return {"heatmap": heatmap, "index": index, "box": box, "mask": mask}


def person_boxes(data: CocoSet, image_id: int) -> np.ndarray:
    """(n, 4) [x0, y0, x1, y1] frame px of the image's person annotations (boxes at least 1 px)."""
    return class_boxes(data, image_id, (PERSON,))[0]


def class_boxes(data: CocoSet, image_id: int, classes: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """The image's annotations of ``classes`` (boxes at least 1 px): (n, 4) [x0, y0, x1, y1] frame
    px and (n,) int index of each one's class in ``classes``."""
    channel = {k: classes.index(c["name"]) for k, c in data.categories.items() if c["name"] in classes}
    kept = [
        a
        for a in data.annotations[image_id]
        if a["category_id"] in channel and a["bbox"][2] >= 1 and a["bbox"][3] >= 1
    ]
    boxes = np.array([xywh_to_xyxy(a["bbox"]) for a in kept], dtype=float).reshape(-1, 4)
    return boxes, np.array([channel[a["category_id"]] for a in kept], dtype=int)


class PeopleWindowDataset(Dataset):
    """Item ``(epoch, index)`` → dict "image" (3, S, S) float RGB in [0, 1], "heatmap" (C, S/4, S/4)
    for the C ``config.classes``,
    "index" (MAX_PEOPLE,), "box" (MAX_PEOPLE, 4), "mask" (MAX_PEOPLE,) for S = ``train_crop``.

    The window's scale is the input width over the frame width times the augmentation's scale
    (log-uniform); mirrored with its flip probability; recoloured, blurred and noised by its
    photometric part, all drawn from the (seed, epoch, index) generator (exact resume)."""

    def __init__(
        self,
        data: CocoSet,
        config: WindowGeometry,
        *,
        augmentation: Augmentation | None = None,
        seed: int = 0,
    ):
        self.data, self.config = data, config
        self.image_ids = sorted(data.images)
        self.augmentation = augmentation or Augmentation.none()
        self.seed = seed

    def __len__(self) -> int:
        return len(self.image_ids)

    def __getitem__(self, key: tuple[int, int]) -> dict[str, Any]:
        epoch, index = key
        rng = sample_rng(self.seed, epoch, index)
        image_id = self.image_ids[index]
        frame = self.data.read_image(image_id)
        classes = tuple(self.config.classes)
        boxes, labels = class_boxes(self.data, image_id, classes)
        side = self.config.train_crop
        zoom, _, _, flip = self.augmentation.geometry(rng)  # the object draw places the window
        scale = self.config.input_width / frame.shape[1] * zoom
        window = side / scale  # frame px
        if len(boxes) and rng.random() < PERSON_CENTRED:
            chosen = boxes[rng.integers(len(boxes))]
            if len(classes) > 1:  # a class first (evenly among those shown), then one of its boxes
                shown = np.unique(labels)
                of_class = np.flatnonzero(labels == shown[rng.integers(len(shown))])
                chosen = boxes[of_class[rng.integers(len(of_class))]]
            centre = (chosen[:2] + chosen[2:]) / 2 + rng.uniform(-0.4, 0.4, 2) * window
        else:
            centre = rng.uniform([0, 0], [frame.shape[1], frame.shape[0]])
        affine = crop_affine(centre, np.array([window, window]), (side, side), 0.0, flip)
        image = self.augmentation.photometric(warp_crop(frame, affine, (side, side)), rng)
        kept, kept_labels = _boxes_in_window(apply_affine(affine, boxes.reshape(-1, 2, 2)), side, labels)
        cells = side // self.config.stride
        targets = centre_targets(
            kept, (cells, cells), self.config.stride, self.config.min_overlap, kept_labels, len(classes)
        )
        return {"image": torch.from_numpy(image_to_tensor_layout(image)), **_tensors(targets)}


def _boxes_in_window(corners: np.ndarray, side: int, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boxes (n, 2, 2) of two corners in window px (a mirror swaps x0 and x1) and their labels
    (n,) → (m, 4) boxes clipped to the window, those with at least ``MIN_VISIBLE`` of their area
    inside, and their (m,) labels."""
    low, high = corners.min(axis=1), corners.max(axis=1)
    clipped_low, clipped_high = np.maximum(low, -0.5), np.minimum(high, side - 0.5)
    area = np.prod(high - low, axis=1)
    inside = np.prod(np.maximum(clipped_high - clipped_low, 0), axis=1)
    keep = inside >= MIN_VISIBLE * np.maximum(area, 1e-9)
    return np.hstack([clipped_low[keep], clipped_high[keep]]), labels[keep]


def _tensors(targets: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(v) for k, v in targets.items()}
