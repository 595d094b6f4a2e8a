"""The three trainable models as :class:`~patriot.training.engine.TrainingTask`: each knows its
network, dataset, loss and validation metrics.

- ``detector``: Faster R-CNN losses (torchvision's own); validation: COCO box mAP.
- ``hrnet``: heatmap MSE on ground-truth-box crops; validation: COCO keypoint OKS AP (sigmas from
  the keypoint file) and keypoint pixel errors, decoded with DARK.
- ``encdec``: reconstruction + bin + offset + reference-point losses; validation: yaw error
  (relative to the crop's viewing ray), % within 0.5° and 2°, reconstruction MSE, and the deck
  distance of the predicted reference point's ray ∩ deck to the true position.
"""

from __future__ import annotations

import hashlib
import math
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from patriot.assets import aircraft_classes, load_aircraft
from patriot.data.augment import Augmentation
from patriot.data.coco_dataset import (
    CocoSet,
    DetectionDataset,
    KeypointCropDataset,
    YawCropDataset,
    crop_points_from_normalised,
    detection_collate,
)
from patriot.data.codecs import HeatmapCodec, YawBinCodec
from patriot.data.crops import apply_affine, invert_affine
from patriot.evaluation.coco_scores import bbox_map, keypoint_ap, pixel_errors
from patriot.geometry.camera import pixels_to_deck
from patriot.models.detector import DetectorConfig, build_detector
from patriot.models.encdec import (
    EncDecConfig,
    EncoderDecoder,
    calibrated_sigmas,
    confidence_from_mse,
    crop_yaw_confidence,
    encdec_loss,
    reconstruction_mse,
)
from patriot.models.hrnet import HRNetConfig, HRNetKeypoints, coordinate_loss, heatmap_loss
from patriot.records import wrap_deg

DETECTOR_AUGMENTATION = Augmentation(scale=(0.8, 1.6), shift=0.15, rotation_deg=0.0)
KEYPOINT_AUGMENTATION = Augmentation()


def detector_augmentation(camera_effects: float = 0.0) -> Augmentation:
    """The detector's augmentation; with ``camera_effects`` > 0 each real-camera degradation
    (low-sun cast, haze, motion blur, JPEG) is added with that probability."""
    if camera_effects <= 0:
        return DETECTOR_AUGMENTATION
    return Augmentation.camera(DETECTOR_AUGMENTATION, camera_effects)


# hrnet: weight of the soft-argmax L1 (cells) beside the heatmap MSE; ≈ 3× the MSE at the start
# (errors ≈ 15 cells), a tenth of it once keypoints are within ≈ 0.2 cells
COORDINATE_LOSS_WEIGHT = 1e-3
YAW_AUGMENTATION = Augmentation(scale=(0.9, 1.1), shift=0.05, rotation_deg=0.0, flip=0.0)


def data_record(train: CocoSet, val: CocoSet | None) -> dict[str, Any]:
    """Which data a model was trained on: paths, sizes and the annotation file's SHA-256 prefix."""

    def describe(data: CocoSet) -> dict[str, Any]:
        digest = hashlib.sha256((data.root / "annotations.json").read_bytes()).hexdigest()[:16]
        return {
            "path": str(data.root.resolve()),
            "images": len(data.images),
            "annotations": sum(len(a) for a in data.annotations.values()),
            "annotations_sha256": digest,
        }

    return {"train": describe(train), "val": describe(val) if val is not None else None}


def aircraft_category_names(data: CocoSet) -> list[str]:
    """The dataset's aircraft categories (those with a keypoint file), in category-id order."""
    return [name for name in data.class_names if name in aircraft_classes()]


def spread(items: list[Any], limit: int) -> list[Any]:
    """At most ``limit`` items evenly spaced through ``items`` (validation subsets)."""
    if len(items) <= limit:
        return list(items)
    return [items[i] for i in np.linspace(0, len(items) - 1, limit).round().astype(int)]


def stack(samples: list[dict[str, Any]]) -> dict[str, Any]:
    """Collate dict samples: tensors stacked, numbers to tensors."""
    return {
        k: torch.stack([s[k] for s in samples])
        if torch.is_tensor(samples[0][k])
        else torch.tensor([s[k] for s in samples])
        for k in samples[0]
    }


class DetectorTask:
    name = "detector"
    init_may_differ: tuple[str, ...] = ()

    def __init__(
        self,
        train: CocoSet,
        val: CocoSet | None = None,
        *,
        config: DetectorConfig | None = None,
        augmentation: Augmentation = DETECTOR_AUGMENTATION,
        seed: int = 0,
    ):
        self.train_data, self.val_data = train, val
        self.config = config or DetectorConfig(tuple(train.class_names))
        self.classes = list(self.config.class_names)
        sizes = {"min_size": self.config.min_size, "max_size": self.config.max_size}
        self.train_set = DetectionDataset(train, self.classes, augmentation=augmentation, seed=seed, **sizes)
        self._sizes = sizes

    def model_config(self) -> DetectorConfig:
        return self.config

    def image_categories(self) -> list[set[str]]:
        """The classes of each training image, for repeat-factor sampling (engine ``repeat_factor``)."""
        return self.train_set.image_categories()

    def build_model(self) -> nn.Module:
        return build_detector(self.config)

    def collate(self, samples: list[Any]) -> Any:
        return detection_collate(samples)

    def loss(
        self, model: nn.Module, batch: Any, device: torch.device
    ) -> tuple[torch.Tensor, dict[str, float]]:
        images, targets = batch
        images = [image.to(device) for image in images]
        targets = [{"boxes": t["boxes"].to(device), "labels": t["labels"].to(device)} for t in targets]
        losses = model(images, targets)
        return sum(losses.values()), {k.removeprefix("loss_"): v.item() for k, v in losses.items()}

    @torch.no_grad()
    def validate(self, model: nn.Module, device: torch.device, limit: int, progress: bool) -> dict[str, Any]:
        data = self.val_data or self.train_data
        dataset = DetectionDataset(data, self.classes, **self._sizes)
        category_of = {c["name"]: k for k, c in data.categories.items()}
        indices = spread(list(range(len(dataset))), limit)
        results = []
        model.eval()
        for index in tqdm(indices, desc="validate detector", leave=False, disable=not progress):
            image, target = dataset[(0, index)]
            output = model([image.to(device)])[0]
            inverse = invert_affine(target["affine"].numpy())
            boxes = apply_affine(inverse, output["boxes"].cpu().numpy().reshape(-1, 2, 2)).reshape(-1, 4)
            for box, label, score in zip(
                boxes, output["labels"].tolist(), output["scores"].tolist(), strict=True
            ):
                category = category_of.get(self.classes[label - 1])
                if category is not None:
                    x0, y0, x1, y1 = (float(v) for v in box)
                    results.append(
                        {
                            "image_id": int(target["image_id"]),
                            "category_id": category,
                            "bbox": [x0, y0, x1 - x0, y1 - y0],
                            "score": float(score),
                        }
                    )
        model.train()
        image_ids = [dataset.image_ids[i] for i in indices]
        return {"val_on": "val" if self.val_data else "train", **bbox_map(data, image_ids, results)}

    def metadata(self) -> dict[str, Any]:
        return {"classes": self.classes, "keypoints": [], "data": data_record(self.train_data, self.val_data)}

    def final_config(self, model_config: DetectorConfig, metrics: dict[str, Any]) -> DetectorConfig:
        return model_config


class KeypointTask:
    name = "hrnet"
    init_may_differ = ("input_size",)  # fully convolutional: the crop size is not in the weights

    def __init__(
        self,
        train: CocoSet,
        val: CocoSet | None = None,
        *,
        config: HRNetConfig | None = None,
        augmentation: Augmentation = KEYPOINT_AUGMENTATION,
        seed: int = 0,
        coordinate_weight: float = COORDINATE_LOSS_WEIGHT,
    ):
        self.train_data, self.val_data = train, val
        self.coordinate_weight = coordinate_weight
        self.keypoint_names = train.keypoint_names
        self.config = config or HRNetConfig(num_keypoints=len(self.keypoint_names))
        self.codec = HeatmapCodec(self.config.input_size, self.config.stride, self.config.sigma)
        self.train_set = KeypointCropDataset(train, self.codec, augmentation=augmentation, seed=seed)
        self.sigmas = load_aircraft(aircraft_category_names(train)[0]).sigmas

    def model_config(self) -> HRNetConfig:
        return self.config

    def build_model(self) -> nn.Module:
        return HRNetKeypoints(self.config)

    def collate(self, samples: list[Any]) -> Any:
        return stack(samples)

    def loss(
        self, model: nn.Module, batch: Any, device: torch.device
    ) -> tuple[torch.Tensor, dict[str, float]]:
        predicted = model(batch["image"].to(device))
        weights = batch["weights"].to(device)
        heatmap = heatmap_loss(predicted, batch["heatmaps"].to(device), weights)
        if not self.coordinate_weight:
            return heatmap, {}
        coordinates = coordinate_loss(predicted, batch["cells"].to(device), weights)
        loss = heatmap + self.coordinate_weight * coordinates
        return loss, {"heatmap": float(heatmap.detach()), "cells_l1": float(coordinates.detach())}

    @torch.no_grad()
    def validate(
        self, model: nn.Module, device: torch.device, limit: int, progress: bool, batch_size: int = 16
    ) -> dict[str, Any]:
        data = self.val_data or self.train_data
        dataset = KeypointCropDataset(data, self.codec)
        indices = spread(list(range(len(dataset))), limit)
        results, errors, image_ids = [], [], set()
        model.eval()
        for start in tqdm(
            range(0, len(indices), batch_size), desc="validate hrnet", leave=False, disable=not progress
        ):
            batch = stack([dataset[(0, i)] for i in indices[start : start + batch_size]])
            heatmaps = model(batch["image"].to(device)).float().cpu().numpy()
            crop_xy, confidence = self.codec.decode(heatmaps, "dark")
            for j in range(len(crop_xy)):
                xy = apply_affine(invert_affine(batch["affine"][j].numpy()), crop_xy[j])
                truth = batch["keypoints"][j].numpy()
                visible = truth[:, 2] == 2
                errors.extend(np.linalg.norm(xy[visible] - truth[visible, :2], axis=1).tolist())
                ann = dataset.annotations[indices[start + j]]
                image_ids.add(int(ann["image_id"]))
                flat = np.column_stack([xy, confidence[j]]).reshape(-1)
                results.append(
                    {
                        "image_id": int(ann["image_id"]),
                        "category_id": int(ann["category_id"]),
                        "keypoints": flat.tolist(),
                        "score": float(confidence[j].mean()),
                    }
                )
        model.train()
        metrics = keypoint_ap(data, sorted(image_ids), results, self.sigmas)
        return {"val_on": "val" if self.val_data else "train", **metrics, **pixel_errors(np.array(errors))}

    def metadata(self) -> dict[str, Any]:
        classes = aircraft_category_names(self.train_data)
        return {
            "classes": classes,
            "keypoints": self.keypoint_names,
            "data": data_record(self.train_data, self.val_data),
        }

    def final_config(self, model_config: HRNetConfig, metrics: dict[str, Any]) -> HRNetConfig:
        return model_config


class YawTask:
    name = "encdec"
    init_may_differ = ("reconstruction_scale", "reference_sigma_px", "yaw_sigma_deg")  # from validation

    def __init__(
        self,
        train: CocoSet,
        val: CocoSet | None = None,
        *,
        config: EncDecConfig | None = None,
        augmentation: Augmentation = YAW_AUGMENTATION,
        seed: int = 0,
    ):
        self.train_data, self.val_data = train, val
        self.config = config or EncDecConfig()
        self.codec = YawBinCodec(self.config.num_bins, self.config.overlap)
        self.train_set = YawCropDataset(
            train, self.codec, input_size=self.config.input_size, augmentation=augmentation, seed=seed
        )

    def model_config(self) -> EncDecConfig:
        return self.config

    def build_model(self) -> nn.Module:
        return EncoderDecoder(self.config)

    def collate(self, samples: list[Any]) -> Any:
        return stack(samples)

    def loss(
        self, model: nn.Module, batch: Any, device: torch.device
    ) -> tuple[torch.Tensor, dict[str, float]]:
        images = batch["image"].to(device)
        outputs = model(images)
        targets = {k: batch[k].to(device) for k in ("label", "covered", "offset", "reference")}
        return encdec_loss(outputs, images, targets, self.config.loss_weights)

    @torch.no_grad()
    def validate(
        self, model: nn.Module, device: torch.device, limit: int, progress: bool, batch_size: int = 32
    ) -> dict[str, Any]:
        data = self.val_data or self.train_data
        dataset = YawCropDataset(data, self.codec, input_size=self.config.input_size)
        indices = spread(list(range(len(dataset))), limit)
        errors, bin_probabilities, mse, distances, pixel_errors = [], [], [], [], []
        model.eval()
        for start in tqdm(
            range(0, len(indices), batch_size), desc="validate encdec", leave=False, disable=not progress
        ):
            batch = stack([dataset[(0, i)] for i in indices[start : start + batch_size]])
            images = batch["image"].to(device)
            outputs = model(images)
            yaw, bin_probability = self.codec.decode(
                outputs["bin_logits"].cpu().numpy(), outputs["bin_offsets"].cpu().numpy()
            )
            bin_probabilities.extend(bin_probability.tolist())
            errors.extend(np.abs(wrap_deg(yaw - batch["yaw_rel"].numpy())).tolist())
            predicted = crop_points_from_normalised(
                outputs["reference"].cpu().numpy(), self.config.input_size
            )
            truth = crop_points_from_normalised(batch["reference"].numpy(), self.config.input_size)
            pixel_errors.extend(np.hypot(*(predicted - truth).T).tolist())
            for k, index in enumerate(indices[start : start + batch_size]):
                ann = dataset.annotations[index]
                camera = data.cameras[data.images[ann["image_id"]]["camera"]]
                pixel = apply_affine(invert_affine(batch["affine"][k].numpy()), predicted[k])
                deck = pixels_to_deck(camera, pixel[None])[0]
                distances.append(float(np.hypot(deck[0] - ann["pose"]["x"], deck[1] - ann["pose"]["y"])))
            mse.extend(reconstruction_mse(outputs, images).cpu().tolist())
        model.train()
        errors_array, mse_array = np.array(errors), np.array(mse)
        # the confidence the pipeline gives each crop, at the reconstruction scale recorded below
        reconstruction = confidence_from_mse(torch.from_numpy(mse_array), float(np.median(mse_array)))
        confidence = crop_yaw_confidence(np.array(bin_probabilities), reconstruction.numpy())
        sigmas = calibrated_sigmas(errors_array, confidence, np.array(pixel_errors))
        return {
            "val_on": "val" if self.val_data else "train",
            "yaw_median_deg": round(float(np.median(errors_array)), 4),
            "yaw_p95_deg": round(float(np.percentile(errors_array, 95)), 4),
            "yaw_within_0.5deg": round(float((errors_array <= 0.5).mean()), 4),
            "yaw_within_2deg": round(float((errors_array <= 2.0).mean()), 4),
            "rec_mse_median": round(float(np.median(mse)), 6),
            "ref_median_m": round(float(np.nanmedian(distances)), 4),
            "ref_within_1m": round(float(np.mean(np.array(distances) <= 1.0)), 4),
            "ref_median_px": round(float(np.median(pixel_errors)), 4),
            "ref_p90_px": round(float(np.percentile(pixel_errors, 90)), 4),
            "sigma_yaw_deg": round(sigmas["yaw_sigma_deg"], 4),
            "sigma_reference_px": round(sigmas["reference_sigma_px"], 4),
        }

    def metadata(self) -> dict[str, Any]:
        return {
            "classes": aircraft_category_names(self.train_data),
            "keypoints": [],
            "data": data_record(self.train_data, self.val_data),
        }

    def final_config(self, model_config: EncDecConfig, metrics: dict[str, Any]) -> EncDecConfig:
        """Record the validation reconstruction MSE as the confidence scale, and the σs of the
        pipeline's covariances from the validation errors' 90th percentiles
        (:func:`patriot.models.encdec.calibrated_sigmas`): the reference point's per axis, the
        yaw's at confidence 1. Metrics from before those (a resumed older run) give the reference
        σ from the median error / sqrt(2 ln 2) and leave the yaw σ as configured."""
        values = model_config.to_json()
        if metrics.get("rec_mse_median"):
            values["reconstruction_scale"] = float(metrics["rec_mse_median"])
        if metrics.get("sigma_reference_px"):
            values["reference_sigma_px"] = float(metrics["sigma_reference_px"])
        elif metrics.get("ref_median_px"):
            values["reference_sigma_px"] = float(metrics["ref_median_px"]) / math.sqrt(2.0 * math.log(2.0))
        if metrics.get("sigma_yaw_deg"):
            values["yaw_sigma_deg"] = float(metrics["sigma_yaw_deg"])
        return EncDecConfig.from_json(values)
