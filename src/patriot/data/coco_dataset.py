"""Torch datasets over a SPEC 3 dataset directory (``annotations.json`` in COCO keypoints format,
``frames/<camera>/<frame>.png``, ``cameras.json``) for the three trainable models:

- :class:`DetectionDataset`: whole images (resized to the detector's input size) with boxes and
  class labels, for Faster R-CNN.
- :class:`KeypointCropDataset`: one affine crop per aircraft annotation with its heatmap targets,
  for the top-down HRNet.
- :class:`YawCropDataset`: one square crop per aircraft annotation with its yaw-bin targets, for
  the encoder-decoder.

Items are addressed by ``(epoch, index)`` so each sample's augmentation is drawn from a generator
seeded by (seed, epoch, index): training is reproducible and resumable exactly
(:mod:`patriot.data.augment`). Images are BGR uint8 on disk; the networks get RGB float in [0, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from patriot.assets import aircraft_classes, load_aircraft
from patriot.data.augment import Augmentation, sample_rng
from patriot.data.codecs import HeatmapCodec, YawBinCodec
from patriot.data.crops import (
    apply_affine,
    box_to_centre_size,
    compose_affine,
    crop_affine,
    fit_size,
    image_to_tensor_layout,
    resize_image,
    warp_crop,
)
from patriot.errors import PatriotError
from patriot.geometry.camera import Camera, load_cameras, pixel_rays, project_points
from patriot.io import read_json
from patriot.records import wrap_deg


@dataclass
class CocoSet:
    """A dataset directory's COCO file, indexed. ``annotations`` maps image id → its annotations."""

    root: Path
    coco: dict[str, Any]
    images: dict[int, dict[str, Any]]
    annotations: dict[int, list[dict[str, Any]]]
    categories: dict[int, dict[str, Any]]
    cameras: dict[str, Camera] = field(default_factory=dict)

    @property
    def class_names(self) -> list[str]:
        """Category names in category-id order (the detector's classes)."""
        return [self.categories[k]["name"] for k in sorted(self.categories)]

    @property
    def keypoint_names(self) -> list[str]:
        """The keypoint names of the aircraft categories (all share one keypoint set, SPEC 2)."""
        names = [
            c.get("keypoints") or [] for c in self.categories.values() if c["name"] in aircraft_classes()
        ]
        names = [n for n in names if n]
        if not names:
            raise PatriotError(f"{self.root / 'annotations.json'}: no aircraft category with keypoints")
        if any(n != names[0] for n in names):
            raise PatriotError(f"{self.root / 'annotations.json'}: aircraft categories differ in keypoints")
        return list(names[0])

    def image_path(self, image_id: int) -> Path:
        return self.root / self.images[image_id]["file_name"]

    def read_image(self, image_id: int) -> np.ndarray:
        """The image as BGR uint8 (H, W, 3); a missing or unreadable file is a one-line error."""
        path = self.image_path(image_id)
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise PatriotError(f"{path}: missing or unreadable image")
        return image

    def aircraft_annotations(self, min_keypoints: int = 1) -> list[dict[str, Any]]:
        """Annotations of aircraft categories with at least ``min_keypoints`` labelled keypoints and a
        non-empty box, in (image id, annotation id) order."""
        aircraft = {k for k, c in self.categories.items() if c["name"] in aircraft_classes()}
        out = []
        for image_id in sorted(self.annotations):
            for ann in self.annotations[image_id]:
                if ann["category_id"] not in aircraft or ann["bbox"][2] < 2 or ann["bbox"][3] < 2:
                    continue
                labelled = int((np.asarray(ann.get("keypoints") or [0, 0, 0]).reshape(-1, 3)[:, 2] > 0).sum())
                if labelled >= min_keypoints:
                    out.append(ann)
        return out


def load_coco(root: str | Path) -> CocoSet:
    """Read and index ``root/annotations.json`` (and ``root/cameras.json`` when present)."""
    root = Path(root)
    path = root / "annotations.json"
    if not root.is_dir():
        raise PatriotError(f"{root}: not a dataset directory")
    coco = read_json(path)
    if not isinstance(coco, dict):
        raise PatriotError(f"{path}: expected a COCO object")
    for key in ("images", "annotations", "categories"):
        if not isinstance(coco.get(key), list):
            raise PatriotError(f"{path}: missing COCO list {key!r}")
    images = {int(im["id"]): im for im in coco["images"]}
    categories = {int(c["id"]): c for c in coco["categories"]}
    annotations: dict[int, list[dict[str, Any]]] = {k: [] for k in images}
    for ann in coco["annotations"]:
        where = f"{path}: annotation {ann.get('id')!r}"
        if ann.get("image_id") not in images:
            raise PatriotError(f"{where} names an unknown image_id")
        if ann.get("category_id") not in categories:
            raise PatriotError(f"{where} has an unknown category_id")
        bbox = ann.get("bbox")
        if not (isinstance(bbox, list) and len(bbox) == 4):
            raise PatriotError(f"{where}: bbox must be [x, y, w, h]")
        annotations[ann["image_id"]].append(ann)
    cameras = {}
    if (root / "cameras.json").exists():
        cameras = {c.name: c for c in load_cameras(root / "cameras.json")}
    return CocoSet(root, coco, images, annotations, categories, cameras)


def concatenate_coco(sets: list[CocoSet]) -> CocoSet:
    """Several dataset directories as one :class:`CocoSet`: images and annotations renumbered in
    turn, image files named by absolute path, categories joined by name (the first set's ids
    first, new names after). Its ``root`` is the first set's; one set is returned as it is."""
    if len(sets) == 1:
        return sets[0]
    ids: dict[str, int] = {}
    categories: dict[int, dict[str, Any]] = {}
    images: dict[int, dict[str, Any]] = {}
    annotations: dict[int, list[dict[str, Any]]] = {}
    next_image = next_annotation = 1
    for data in sets:
        to_new: dict[int, int] = {}
        for old_id, category in sorted(data.categories.items()):
            if category["name"] not in ids:
                ids[category["name"]] = old_id if old_id not in categories else max(categories) + 1
                categories[ids[category["name"]]] = {**category, "id": ids[category["name"]]}
            to_new[old_id] = ids[category["name"]]
        for old_id in sorted(data.images):
            image = dict(data.images[old_id])
            image["id"], image["file_name"] = next_image, str(data.image_path(old_id).resolve())
            images[next_image] = image
            annotations[next_image] = []
            for ann in data.annotations[old_id]:
                annotations[next_image].append(
                    {
                        **ann,
                        "id": next_annotation,
                        "image_id": next_image,
                        "category_id": to_new[ann["category_id"]],
                    }
                )
                next_annotation += 1
            next_image += 1
    coco = {
        "images": list(images.values()),
        "annotations": [a for anns in annotations.values() for a in anns],
        "categories": list(categories.values()),
    }
    cameras = {name: camera for data in sets for name, camera in data.cameras.items()}
    return CocoSet(sets[0].root, coco, images, annotations, categories, cameras)


def flip_permutation(keypoint_names: list[str], class_name: str = "fa18") -> np.ndarray:
    """(k,) index permutation that swaps left/right keypoints under a mirror, from the flip pairs
    of the class's keypoint file (:func:`patriot.assets.load_aircraft`)."""
    model = load_aircraft(class_name)
    permutation = np.arange(len(keypoint_names))
    index = {name: i for i, name in enumerate(keypoint_names)}
    for a, b in model.flip_pairs:
        name_a, name_b = model.keypoint_names[a], model.keypoint_names[b]
        if name_a not in index or name_b not in index:
            raise PatriotError(f"keypoint set lacks flip pair {name_a!r}/{name_b!r} of {class_name}")
        permutation[index[name_a]], permutation[index[name_b]] = index[name_b], index[name_a]
    return permutation


def xywh_to_xyxy(bbox: Any) -> np.ndarray:
    x, y, w, h = (float(v) for v in bbox)
    return np.array([x, y, x + w, y + h])


class DetectionDataset(Dataset):
    """Whole images for Faster R-CNN. Item ``(epoch, index)`` → (image (3, H, W) float RGB in [0, 1],
    target {"boxes": (n, 4) float xyxy px, "labels": (n,) int64 (1 + class index),
    "image_id": int, "affine": (2, 3) original image → network input}), the image resized to fit ``max_size``×``min_size`` (what the model's own
    transform would do), zoomed/shifted/mirrored and recoloured when augmenting. A key
    ``(epoch, index, copy)`` is the copy-th showing of the image in a repeat-factor epoch, with its
    own augmentation."""

    def __init__(
        self,
        data: CocoSet,
        class_names: list[str],
        *,
        min_size: int = 360,
        max_size: int = 640,
        augmentation: Augmentation | None = None,
        seed: int = 0,
    ):
        self.data = data
        self.image_ids = sorted(data.images)
        self.label_of = {
            k: class_names.index(c["name"]) + 1
            for k, c in data.categories.items()
            if c["name"] in class_names
        }
        self.min_size, self.max_size = min_size, max_size
        self.augmentation = augmentation or Augmentation.none()
        self.seed = seed

    def __len__(self) -> int:
        return len(self.image_ids)

    def image_categories(self) -> list[set[str]]:
        """Per dataset index, the names of the trained classes the image has boxes of."""
        names = {k: c["name"] for k, c in self.data.categories.items() if k in self.label_of}
        return [
            {names[a["category_id"]] for a in self.data.annotations[i] if a["category_id"] in names}
            for i in self.image_ids
        ]

    def __getitem__(self, key: tuple[int, ...]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        epoch, index, copy = (*key, 0) if len(key) == 2 else key
        rng = sample_rng(self.seed, epoch, index, copy)
        image_id = self.image_ids[index]
        original = self.data.read_image(image_id)
        fitted = fit_size(original.shape[1], original.shape[0], self.min_size, self.max_size)
        image, affine = resize_image(original, fitted)
        height, width = image.shape[:2]
        scale, shift, _, flip = self.augmentation.geometry(rng)
        if scale != 1.0 or flip or shift.any():
            size = np.array([width, height]) / scale
            centre = np.array([(width - 1) / 2, (height - 1) / 2]) + shift * size
            zoom = crop_affine(centre, size, (width, height), 0.0, flip)
            image = cv2.warpAffine(
                image, zoom, (width, height), flags=cv2.INTER_LINEAR, borderValue=(127, 127, 127)
            )
            affine = compose_affine(zoom, affine)
        crop = self.augmentation.photometric(image, rng)
        out_size = (width, height)
        boxes, labels = [], []
        for ann in self.data.annotations[image_id]:
            label = self.label_of.get(ann["category_id"])
            if label is None:
                continue
            x0, y0, x1, y1 = xywh_to_xyxy(ann["bbox"])
            corners = apply_affine(affine, np.array([[x0, y0], [x1, y0], [x0, y1], [x1, y1]]))
            low, high = corners.min(axis=0), corners.max(axis=0)
            clipped_low = np.maximum(low, -0.5)  # boxes span pixel edges (SPEC 1 centres)
            clipped_high = np.minimum(high, np.array(out_size, dtype=float) - 0.5)
            full_area = np.prod(high - low)
            kept = np.prod(np.maximum(clipped_high - clipped_low, 0))
            if (clipped_high - clipped_low).min() < 2 or kept < 0.4 * full_area:
                continue
            boxes.append([*clipped_low, *clipped_high])
            labels.append(label)
        target = {
            "boxes": torch.tensor(np.array(boxes, dtype=np.float32).reshape(-1, 4)),
            "labels": torch.tensor(labels, dtype=torch.int64),
            "image_id": torch.tensor(image_id),
            "affine": torch.from_numpy(affine),
        }
        return torch.from_numpy(image_to_tensor_layout(crop)), target


def detection_collate(samples: list[Any]) -> tuple[list[torch.Tensor], list[dict[str, torch.Tensor]]]:
    """Detection batches stay lists (images differ in size)."""
    return [s[0] for s in samples], [s[1] for s in samples]


class KeypointCropDataset(Dataset):
    """Top-down crops for the heatmap network. Item ``(epoch, index)`` → dict with
    "image" (3, H, W) float RGB in [0, 1], "heatmaps" (k, H/s, W/s) float, "weights" (k,) float,
    "cells" (k, 2) float the learnt keypoints in heatmap cells, "affine" (2, 3) float64 image→crop,
    "keypoints" (k, 3) image px + v, "image_id", "ann_id".

    The crop is the annotation box grown to the input aspect × ``padding``, then scaled, shifted,
    rotated and mirrored by the augmentation (keypoints through the same affine, left/right swapped by
    :func:`flip_permutation` under a mirror). Keypoints with v ≥ ``min_visibility`` are learnt.
    """

    def __init__(
        self,
        data: CocoSet,
        codec: HeatmapCodec,
        *,
        padding: float = 1.25,
        augmentation: Augmentation | None = None,
        min_visibility: int = 1,
        min_keypoints: int = 3,
        seed: int = 0,
    ):
        self.data, self.codec, self.padding = data, codec, padding
        self.annotations = data.aircraft_annotations(min_keypoints)
        self.keypoint_names = data.keypoint_names
        self.flip_index = flip_permutation(self.keypoint_names)
        self.augmentation = augmentation or Augmentation.none()
        self.min_visibility, self.seed = min_visibility, seed

    def __len__(self) -> int:
        return len(self.annotations)

    def __getitem__(self, key: tuple[int, int]) -> dict[str, Any]:
        epoch, index = key
        rng = sample_rng(self.seed, epoch, index)
        ann = self.annotations[index]
        image = self.data.read_image(ann["image_id"])
        width, height = self.codec.input_size
        centre, size = box_to_centre_size(xywh_to_xyxy(ann["bbox"]), width / height, self.padding)
        scale, shift, rotation, flip = self.augmentation.geometry(rng)
        size = size * scale
        affine = crop_affine(centre + shift * size, size, self.codec.input_size, rotation, flip)
        crop = self.augmentation.photometric(warp_crop(image, affine, self.codec.input_size), rng)
        keypoints = np.asarray(ann["keypoints"], dtype=float).reshape(-1, 3)
        crop_xy = apply_affine(affine, keypoints[:, :2])
        learnt = keypoints[:, 2] >= self.min_visibility
        if flip:
            crop_xy, learnt = crop_xy[self.flip_index], learnt[self.flip_index]
        heatmaps, weights = self.codec.encode(crop_xy, learnt)
        return {
            "image": torch.from_numpy(image_to_tensor_layout(crop)),
            "heatmaps": torch.from_numpy(heatmaps),
            "weights": torch.from_numpy(weights),
            "cells": torch.from_numpy(self.codec.to_heatmap(crop_xy).astype(np.float32)),
            "affine": torch.from_numpy(affine),
            "keypoints": torch.from_numpy(keypoints),
            "image_id": int(ann["image_id"]),
            "ann_id": int(ann["id"]),
        }


def normalise_crop_points(points: np.ndarray, side: int) -> np.ndarray:
    """Crop pixels (..., 2) of a ``side``-pixel square crop → [-1, 1] across the crop."""
    return (np.asarray(points, dtype=float) - (side - 1) / 2.0) / (side / 2.0)


def crop_points_from_normalised(points: np.ndarray, side: int) -> np.ndarray:
    """The inverse of :func:`normalise_crop_points`."""
    return np.asarray(points, dtype=float) * (side / 2.0) + (side - 1) / 2.0


def ray_azimuth_deg(camera: Camera, pixel: np.ndarray) -> float:
    """Deck-frame azimuth (degrees, counter-clockwise from +x) of the viewing ray through ``pixel``."""
    _, directions = pixel_rays(camera, np.asarray(pixel, dtype=float).reshape(1, 2))
    return math.degrees(math.atan2(directions[0, 1], directions[0, 0]))


class YawCropDataset(Dataset):
    """Square crops for the encoder-decoder. Item ``(epoch, index)`` → dict with "image"
    (3, S, S) float RGB in [0, 1], "label" int, "covered" (B,), "offset" (B,), "reference" (2,):
    the projection of the asset's reference point (x, y, 0) in crop coordinates normalised to
    [-1, 1] over the crop (:func:`normalise_crop_points`), "yaw_rel" float deg, "affine" (2, 3)
    image→crop, "image_id", "ann_id".

    The target is the yaw *relative to the viewing ray through the crop centre*:
    yaw_rel = yaw − azimuth(ray through the crop centre pixel). The network sees appearance, which
    depends on that relative angle, not on where the camera stands; the pipeline adds the ray's
    azimuth back. Mirroring flips yaw_rel's sign (approximate off the principal axis: off by default).
    """

    def __init__(
        self,
        data: CocoSet,
        codec: YawBinCodec,
        *,
        input_size: int = 128,
        padding: float = 1.15,
        augmentation: Augmentation | None = None,
        seed: int = 0,
    ):
        if not data.cameras:
            raise PatriotError(f"{data.root}: cameras.json is needed for the yaw targets")
        self.data, self.codec, self.input_size, self.padding = data, codec, input_size, padding
        self.annotations = []
        for ann in data.aircraft_annotations(min_keypoints=0):
            pose = ann.get("pose")
            if not isinstance(pose, dict) or pose.get("yaw_deg") is None:
                raise PatriotError(
                    f"{data.root / 'annotations.json'}: annotation {ann['id']} lacks pose.yaw_deg"
                )
            self.annotations.append(ann)
        self.augmentation = augmentation or Augmentation.none()
        self.seed = seed

    def __len__(self) -> int:
        return len(self.annotations)

    def __getitem__(self, key: tuple[int, int]) -> dict[str, Any]:
        epoch, index = key
        rng = sample_rng(self.seed, epoch, index)
        ann = self.annotations[index]
        image_info = self.data.images[ann["image_id"]]
        camera = self.data.cameras[image_info["camera"]]
        image = self.data.read_image(ann["image_id"])
        centre, size = box_to_centre_size(xywh_to_xyxy(ann["bbox"]), 1.0, self.padding)
        scale, shift, rotation, flip = self.augmentation.geometry(rng)
        size = size * scale
        centre = centre + shift * size
        output = (self.input_size, self.input_size)
        affine = crop_affine(centre, size, output, rotation, flip)
        crop = self.augmentation.photometric(warp_crop(image, affine, output), rng)
        yaw_rel = float(wrap_deg(float(ann["pose"]["yaw_deg"]) - ray_azimuth_deg(camera, centre)))
        if flip:
            yaw_rel = float(wrap_deg(-yaw_rel))
        label, covered, offset = self.codec.encode(np.array([yaw_rel]))
        reference_pixel, _ = project_points(camera, np.array([[ann["pose"]["x"], ann["pose"]["y"], 0.0]]))
        reference = normalise_crop_points(apply_affine(affine, reference_pixel[0]), self.input_size)
        return {
            "image": torch.from_numpy(image_to_tensor_layout(crop)),
            "label": int(label[0]),
            "covered": torch.from_numpy(covered[0]),
            "offset": torch.from_numpy(offset[0]),
            "reference": torch.from_numpy(reference.astype(np.float32)),
            "yaw_rel": yaw_rel,
            "affine": torch.from_numpy(affine),
            "image_id": int(ann["image_id"]),
            "ann_id": int(ann["id"]),
        }
