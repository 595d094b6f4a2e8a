"""The two bottom-up models as :class:`~patriot.training.engine.TrainingTask` (alongside
:mod:`patriot.training.tasks`): whole frames, every aircraft of a frame in one target.

- ``higherhrnet``: heatmap MSE at strides 4 and 2 + associative-embedding pull/push
  (:func:`patriot.models.higherhrnet.higherhrnet_loss`).
- ``pifpaf``: CIF/CAF confidence BCE, Laplace regression and scale losses
  (:func:`patriot.models.pifpaf.pifpaf_loss`).

Both validate the same way: decode each validation frame, COCO keypoint OKS AP (pycocotools, the
keypoint file's sigmas) and the pixel error of the visible keypoints of each labelled aircraft
matched to its nearest decoded instance. ``pifpaf`` decodes as its pipeline does, with the instance
selection (:mod:`patriot.models.instance_selection`), so the px error is that of the instances the
pipeline keeps: before it (logs up to the 10-epoch ``pifpaf-cpu1`` run) the nearest of every
decoded fragment was scored, and that run's 11.3 px on ``runs/data/val`` is 22 px this way.
The selection's ``min_score`` is chosen by each validation first (the best F1 of a sweep,
:mod:`patriot.training.selection_sweep`; logged as ``selection_*``) and the exported checkpoint
keeps the last one (``PifPafConfig.selection_min_score``), so a network whose confidences are
calibrated differently (the focal loss's) is scored, and run, at its own threshold.

Frames are resized to the network's input size exactly as the pipeline does
(:func:`patriot.data.crops.resize_image`), then zoomed / shifted / turned / mirrored about the
centre by the augmentation (keypoints through the same affine, left/right swapped under a mirror)
and colour-jittered. Keypoints with v ≥ 1 (visible or occluded but labelled) are learnt, as for the
top-down ``hrnet``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn
from torch.utils.data import Dataset
from tqdm import tqdm

from patriot.assets import load_aircraft
from patriot.data.augment import Augmentation, sample_rng
from patriot.data.coco_dataset import CocoSet, flip_permutation
from patriot.data.codecs import HeatmapCodec
from patriot.data.crops import (
    apply_affine,
    compose_affine,
    crop_affine,
    image_to_tensor_layout,
    invert_affine,
    resize_image,
)
from patriot.data.fields import FieldCodec
from patriot.data.tags import multi_instance_heatmaps, tag_indices
from patriot.models.higherhrnet import HigherHRNet, HigherHRNetConfig, decode_higherhrnet, higherhrnet_loss
from patriot.models.instance_selection import select_instances
from patriot.models.pifpaf import Instances, PifPaf, PifPafConfig, decode_pifpaf, pifpaf_loss
from patriot.training.selection_sweep import best_point, sweep_min_score
from patriot.training.tasks import aircraft_category_names, data_record, spread, stack
from patriot.training.validation import keypoint_ap, pixel_errors

BOTTOM_UP_AUGMENTATION = Augmentation(scale=(0.8, 1.25), shift=0.1, rotation_deg=5.0)

Encoder = Callable[[np.ndarray, np.ndarray, np.ndarray], dict[str, np.ndarray]]


class FullFrameDataset(Dataset):
    """Item ``(epoch, index)`` → dict with "image" (3, H, W) RGB in [0, 1] at ``input_size``,
    "affine" (2, 3) original → input pixels, "image_id", and the targets ``encode(keypoints (n, k, 2)
    input px, learnt (n, k) bool, class index (n,))`` returns (as tensors)."""

    def __init__(
        self,
        data: CocoSet,
        classes: tuple[str, ...],
        input_size: tuple[int, int],
        encode: Encoder,
        *,
        augmentation: Augmentation | None = None,
        min_visibility: int = 1,
        seed: int = 0,
    ):
        self.data, self.classes, self.input_size, self.encode = data, classes, tuple(input_size), encode
        self.class_of = {
            k: classes.index(c["name"]) for k, c in data.categories.items() if c["name"] in classes
        }
        self.image_ids = sorted(data.images)
        self.flip_index = flip_permutation(data.keypoint_names)
        self.augmentation = augmentation or Augmentation.none()
        self.min_visibility, self.seed = min_visibility, seed

    def __len__(self) -> int:
        return len(self.image_ids)

    def labels(self, image_id: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(keypoints (n, k, 3) original px + v, class index (n,), annotation ids (n,)) of the
        image's aircraft of ``classes``."""
        anns = [
            a
            for a in self.data.annotations[image_id]
            if a["category_id"] in self.class_of and a.get("keypoints")
        ]
        k = len(self.data.keypoint_names)
        keypoints = np.array([np.asarray(a["keypoints"], float).reshape(k, 3) for a in anns]).reshape(
            -1, k, 3
        )
        classes = np.array([self.class_of[a["category_id"]] for a in anns], dtype=int)
        return keypoints, classes, np.array([a["id"] for a in anns], dtype=int)

    def __getitem__(self, key: tuple[int, int]) -> dict[str, Any]:
        epoch, index = key
        rng = sample_rng(self.seed, epoch, index)
        image_id = self.image_ids[index]
        image, affine = resize_image(self.data.read_image(image_id), self.input_size)
        width, height = self.input_size
        scale, shift, rotation, flip = self.augmentation.geometry(rng)
        if scale != 1.0 or flip or rotation or shift.any():
            size = np.array([width, height]) / scale
            centre = np.array([(width - 1) / 2, (height - 1) / 2]) + shift * size
            zoom = crop_affine(centre, size, self.input_size, rotation, flip)
            image = cv2.warpAffine(
                image, zoom, self.input_size, flags=cv2.INTER_LINEAR, borderValue=(127, 127, 127)
            )
            affine = compose_affine(zoom, affine)
        image = self.augmentation.photometric(image, rng)
        keypoints, classes, _ = self.labels(image_id)
        xy = apply_affine(affine, keypoints[..., :2])
        learnt = keypoints[..., 2] >= self.min_visibility
        if flip:
            xy, learnt = xy[:, self.flip_index], learnt[:, self.flip_index]
        targets = self.encode(xy, learnt, classes)
        return {
            "image": torch.from_numpy(image_to_tensor_layout(image)),
            "affine": torch.from_numpy(affine),
            "image_id": int(image_id),
            **{name: torch.from_numpy(np.ascontiguousarray(value)) for name, value in targets.items()},
        }


class BottomUpTask:
    """What the two bottom-up tasks share: the dataset, metadata and the validation."""

    name = ""
    init_may_differ: tuple[str, ...] = ()
    config: Any

    def __init__(self, train: CocoSet, val: CocoSet | None, *, augmentation: Augmentation, seed: int):
        self.train_data, self.val_data = train, val
        self.keypoint_names = train.keypoint_names
        self.train_set = FullFrameDataset(
            train,
            self.config.classes,
            self.config.input_size,
            self.encode,
            augmentation=augmentation,
            seed=seed,
        )
        self.sigmas = load_aircraft(self.config.classes[0]).sigmas

    def encode(self, keypoints: np.ndarray, learnt: np.ndarray, classes: np.ndarray) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def decode(self, outputs: dict[str, torch.Tensor], index: int) -> Instances:
        """Image ``index`` of a forward pass → its decoded instances, before any selection."""
        raise NotImplementedError

    def model_config(self) -> Any:
        return self.config

    def collate(self, samples: list[Any]) -> Any:
        return stack(samples)

    @torch.no_grad()
    def validate(
        self, model: nn.Module, device: torch.device, limit: int, progress: bool, batch_size: int = 4
    ) -> dict[str, Any]:
        data = self.val_data or self.train_data
        dataset = FullFrameDataset(data, self.config.classes, self.config.input_size, self.encode)
        indices = spread(list(range(len(dataset))), limit)
        category_of = {c["name"]: k for k, c in data.categories.items()}
        decoded: list[tuple[int, Instances]] = []  # per frame: image id, instances in image px
        model.eval()
        for start in tqdm(
            range(0, len(indices), batch_size),
            desc=f"validate {self.name}",
            leave=False,
            disable=not progress,
        ):
            batch = stack([dataset[(0, i)] for i in indices[start : start + batch_size]])
            outputs = model(batch["image"].to(device))
            for j in range(len(batch["image"])):
                instances = self.decode(outputs, j)
                to_image = invert_affine(batch["affine"][j].numpy())
                xy = apply_affine(to_image, np.nan_to_num(instances.keypoints))
                decoded.append((int(batch["image_id"][j]), dataclasses.replace(instances, keypoints=xy)))
        model.train()
        truths = [dataset.labels(image_id)[0] for image_id, _ in decoded]
        kept, selection_metrics = self.select_instances([i for _, i in decoded], truths)
        results, errors = [], []
        for (image_id, _), instances, truth in zip(decoded, kept, truths, strict=True):
            for name, points, conf, score in zip(
                instances.classes, instances.keypoints, instances.confidence, instances.scores, strict=True
            ):
                flat = np.column_stack([points, conf]).reshape(-1)
                results.append(
                    {
                        "image_id": image_id,
                        "category_id": category_of[name],
                        "keypoints": flat.tolist(),
                        "score": float(score),
                    }
                )
            errors += matched_errors(instances.keypoints, instances.confidence, truth)
        image_ids = [dataset.image_ids[i] for i in indices]
        metrics = keypoint_ap(data, image_ids, results, self.sigmas)
        return {
            "val_on": "val" if self.val_data else "train",
            **metrics,
            **pixel_errors(np.array(errors)),
            **selection_metrics,
        }

    def select_instances(
        self, decoded: list[Instances], truths: list[np.ndarray]
    ) -> tuple[list[Instances], dict[str, Any]]:
        """The instances the pipeline would keep of each validation frame's decoded ones (image
        px; labelled keypoints (m, k, 3) per frame), and what choosing them found, to log.
        Default: all of them, nothing to log."""
        return decoded, {}

    def metadata(self) -> dict[str, Any]:
        return {
            "classes": list(self.config.classes),
            "keypoints": self.keypoint_names,
            "data": data_record(self.train_data, self.val_data),
        }

    def final_config(self, model_config: Any, metrics: dict[str, Any]) -> Any:
        return model_config


def matched_errors(xy: np.ndarray, confidence: np.ndarray, truth: np.ndarray) -> list[float]:
    """Pixel errors of each labelled aircraft's visible (v = 2) keypoints against the decoded
    instance with the smallest median distance over the keypoints both have; xy (n, k, 2),
    confidence (n, k), truth (m, k, 3)."""
    errors: list[float] = []
    if len(xy) == 0:
        return errors
    for labelled in truth:
        visible = labelled[:, 2] == 2
        distance = np.linalg.norm(xy - labelled[None, :, :2], axis=-1)  # (n, k)
        usable = (confidence > 0) & visible[None]
        median = np.array(
            [np.median(d[u]) if u.any() else np.inf for d, u in zip(distance, usable, strict=True)]
        )
        best = int(median.argmin())
        if np.isfinite(median[best]):
            errors += distance[best, usable[best]].tolist()
    return errors


class PifPafTask(BottomUpTask):
    name = "pifpaf"
    init_may_differ = ("confidence_loss", "selection_min_score")  # a training choice, from validation

    def __init__(
        self,
        train: CocoSet,
        val: CocoSet | None = None,
        *,
        config: PifPafConfig | None = None,
        augmentation: Augmentation = BOTTOM_UP_AUGMENTATION,
        seed: int = 0,
    ):
        self.config = config or PifPafConfig(classes=tuple(aircraft_category_names(train)))
        c = self.config
        self.codec = FieldCodec(c.input_size, c.stride, c.skeleton, c.sigmas, c.radius)
        super().__init__(train, val, augmentation=augmentation, seed=seed)

    def encode(self, keypoints: np.ndarray, learnt: np.ndarray, classes: np.ndarray) -> dict[str, np.ndarray]:
        """CIF per class (C·k, 4, H, W) and the class-agnostic CAF (e, 7, H, W)."""
        cifs = []
        _, caf = self.codec.encode(keypoints, learnt)
        for class_index in range(len(self.config.classes)):
            mine = classes == class_index
            cif, _ = self.codec.encode(keypoints[mine], learnt[mine])
            cifs.append(cif)
        return {"cif": np.concatenate(cifs), "caf": caf}

    def decode(self, outputs: dict[str, torch.Tensor], index: int) -> Instances:
        return decode_pifpaf(outputs, index, self.config, selection=None)

    def select_instances(
        self, decoded: list[Instances], truths: list[np.ndarray]
    ) -> tuple[list[Instances], dict[str, Any]]:
        """Sweep ``min_score`` (:mod:`patriot.training.selection_sweep`) and select at the best F1's."""
        points = sweep_min_score(
            [(i.keypoints, i.confidence, truth) for i, truth in zip(decoded, truths, strict=True)],
            self.config.selection,
        )
        best = best_point(points)
        options = dataclasses.replace(self.config.selection, min_score=best.min_score)
        metrics = {
            "selection_min_score": best.min_score,
            "selection_recall": round(best.recall, 4),
            "selection_false_per_frame": round(best.false_per_frame, 3),
            "selection_f1": round(best.f1, 4),
        }
        return [select_instances(i, options) for i in decoded], metrics

    def final_config(self, model_config: PifPafConfig, metrics: dict[str, Any]) -> PifPafConfig:
        """The trained config with the ``min_score`` the last validation chose."""
        if "selection_min_score" not in metrics:
            return model_config
        return dataclasses.replace(model_config, selection_min_score=float(metrics["selection_min_score"]))

    def build_model(self) -> nn.Module:
        return PifPaf(self.config)

    def loss(
        self, model: nn.Module, batch: Any, device: torch.device
    ) -> tuple[torch.Tensor, dict[str, float]]:
        outputs = model(batch["image"].to(device))
        return pifpaf_loss(
            outputs,
            batch["cif"].to(device),
            batch["caf"].to(device),
            self.config.loss_weights,
            self.config.confidence_loss,
        )


class HigherHRNetTask(BottomUpTask):
    name = "higherhrnet"
    init_may_differ = ("heatmap_loss",)  # a training choice, not in the weights

    def __init__(
        self,
        train: CocoSet,
        val: CocoSet | None = None,
        *,
        config: HigherHRNetConfig | None = None,
        augmentation: Augmentation = BOTTOM_UP_AUGMENTATION,
        seed: int = 0,
    ):
        self.config = config or HigherHRNetConfig(classes=tuple(aircraft_category_names(train)))
        low, high = self.config.strides
        self.low = HeatmapCodec(self.config.input_size, low, self.config.sigma)
        self.high = HeatmapCodec(self.config.input_size, high, self.config.sigma)
        super().__init__(train, val, augmentation=augmentation, seed=seed)

    def encode(self, keypoints: np.ndarray, learnt: np.ndarray, classes: np.ndarray) -> dict[str, np.ndarray]:
        """Per-class heatmaps at both strides (C·k, ·, ·) and the tag indices of every aircraft."""
        low, high = [], []
        for class_index in range(len(self.config.classes)):
            mine = classes == class_index
            low.append(multi_instance_heatmaps(self.low, keypoints[mine], learnt[mine]))
            high.append(multi_instance_heatmaps(self.high, keypoints[mine], learnt[mine]))
        index, valid = tag_indices(self.low, keypoints, learnt, self.config.max_instances)
        if index.shape[1] == 0:  # no aircraft in the frame
            index = np.zeros((self.config.max_instances, self.config.num_keypoints), np.int64)
            valid = np.zeros_like(index, dtype=bool)
        return {
            "heatmaps_low": np.concatenate(low),
            "heatmaps_high": np.concatenate(high),
            "tag_index": index,
            "tag_valid": valid,
        }

    def decode(self, outputs: dict[str, torch.Tensor], index: int) -> Instances:
        return decode_higherhrnet(outputs, index, self.config)

    def build_model(self) -> nn.Module:
        return HigherHRNet(self.config)

    def loss(
        self, model: nn.Module, batch: Any, device: torch.device
    ) -> tuple[torch.Tensor, dict[str, float]]:
        outputs = model(batch["image"].to(device))
        targets = {
            k: batch[k].to(device) for k in ("heatmaps_low", "heatmaps_high", "tag_index", "tag_valid")
        }
        return higherhrnet_loss(outputs, targets, self.config.tag_weight, self.config.heatmap_loss)
