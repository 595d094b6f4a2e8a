"""The two bottom-up models as :class:`~patriot.training.engine.TrainingTask` (alongside
:mod:`patriot.training.tasks`): whole frames, every aircraft of a frame in one target.

- ``higherhrnet``: heatmap MSE at strides 4 and 2 + associative-embedding pull/push
  (:func:`patriot.models.higherhrnet.higherhrnet_loss`).
- ``pifpaf``: CIF/CAF confidence BCE, Laplace regression and scale losses
  (:func:`patriot.models.pifpaf.pifpaf_loss`).

Both validate the same way: decode each validation frame, COCO keypoint OKS AP (pycocotools, the
keypoint file's sigmas) and the pixel error of the visible keypoints of each labelled aircraft
matched to its nearest decoded instance. Both decode as their pipelines do, with the instance
selection (:mod:`patriot.models.instance_selection`), so the px error is that of the instances
the pipeline keeps, not of the nearest of every decoded fragment (which scores a network with
fragmented instances about twice as well as it runs). The selection's ``min_score`` is chosen by each validation
first (the best F1 of a sweep, :mod:`patriot.training.selection_sweep`; logged as
``selection_*``) and the exported checkpoint keeps the last one (``selection_min_score`` of the
model config), so a network whose confidences are calibrated differently (the focal loss's) is
scored, and run, at its own threshold.

Frames are resized to the network's input size exactly as the pipeline does
(:func:`patriot.data.crops.resize_image`), then zoomed / shifted / turned / mirrored about the
centre by the augmentation (keypoints through the same affine, left/right swapped under a mirror)
and colour-jittered. With a ``train_crop`` in the model's config the network trains on square
windows of that side cut from the resized frame (centred on a random aircraft, jittered, or, one
time in five, anywhere; then the same augmentation), and still runs on the whole frame: it is
fully convolutional, and a 320-px window of a 960 × 544 frame costs a fifth of the frame's step.
Keypoints with v ≥ 1 (visible or occluded but labelled) are learnt, as for the top-down ``hrnet``.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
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
from patriot.errors import PatriotError
from patriot.evaluation.coco_scores import keypoint_ap, pixel_errors
from patriot.models.checkpoint import load_checkpoint
from patriot.models.higherhrnet import (
    HigherHRNet,
    HigherHRNetConfig,
    decode_higherhrnet,
    higherhrnet_loss,
)
from patriot.models.higherhrnet import start_from_topdown as start_higherhrnet_from_topdown
from patriot.models.instance_selection import select_instances
from patriot.models.pifpaf import (
    Instances,
    PifPaf,
    PifPafConfig,
    decode_pifpaf,
    pifpaf_loss,
)
from patriot.models.pifpaf import start_from_topdown as start_pifpaf_from_topdown
from patriot.training.selection_sweep import best_point, sweep_min_score
from patriot.training.tasks import aircraft_category_names, data_record, spread, stack

BOTTOM_UP_AUGMENTATION = Augmentation(scale=(0.8, 1.25), shift=0.1, rotation_deg=5.0)

# encode(keypoints (n, k, 2) px, learnt (n, k), class index (n,), size=(W, H) of the image they are in)
Encoder = Callable[..., dict[str, np.ndarray]]

CROP_ANYWHERE = 0.2  # the share of training crops centred anywhere rather than on an aircraft
CROP_JITTER = 0.3  # an aircraft-centred crop's centre moves up to this share of its side


class FullFrameDataset(Dataset):
    """Item ``(epoch, index)`` → dict with "image" (3, H, W) RGB in [0, 1] at ``input_size`` (or
    (3, crop, crop) with ``crop``: a window of the frame resized to ``input_size``), "affine" (2, 3)
    original → item pixels, "image_id", and the targets ``encode(keypoints (n, k, 2) item px,
    learnt (n, k) bool, class index (n,), size=(W, H) of the item)`` returns (as tensors)."""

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
        crop: int = 0,
    ):
        self.data, self.classes, self.input_size, self.encode = data, classes, tuple(input_size), encode
        self.crop = int(crop)
        self.output_size = (self.crop, self.crop) if self.crop else self.input_size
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
        keypoints, classes, _ = self.labels(image_id)
        learnt = keypoints[..., 2] >= self.min_visibility
        width, height = self.output_size
        scale, shift, rotation, flip = self.augmentation.geometry(rng)
        if self.crop or scale != 1.0 or flip or rotation or shift.any():
            size = np.array([width, height]) / scale
            if self.crop:
                centre = self.crop_centre(apply_affine(affine, keypoints[..., :2]), learnt, rng)
            else:
                centre = np.array([(width - 1) / 2, (height - 1) / 2])
            zoom = crop_affine(centre + shift * size, size, self.output_size, rotation, flip)
            image = cv2.warpAffine(
                image, zoom, self.output_size, flags=cv2.INTER_LINEAR, borderValue=(127, 127, 127)
            )
            affine = compose_affine(zoom, affine)
        image = self.augmentation.photometric(image, rng)
        xy = apply_affine(affine, keypoints[..., :2])
        if flip:
            xy, learnt = xy[:, self.flip_index], learnt[:, self.flip_index]
        targets = self.encode(xy, learnt, classes, size=self.output_size)
        return {
            "image": torch.from_numpy(image_to_tensor_layout(image)),
            "affine": torch.from_numpy(affine),
            "image_id": int(image_id),
            **{name: torch.from_numpy(np.ascontiguousarray(value)) for name, value in targets.items()},
        }

    def crop_centre(self, xy: np.ndarray, learnt: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """A training crop's centre in resized-frame px: the mean of a random aircraft's learnt
        keypoints xy (n, k, 2) moved up to ``CROP_JITTER`` of the crop each way, or (with
        ``CROP_ANYWHERE``, or no aircraft) anywhere in the frame."""
        labelled = np.flatnonzero(learnt.any(axis=1))
        anywhere = rng.random() < CROP_ANYWHERE
        if anywhere or len(labelled) == 0:
            return rng.random(2) * (np.array(self.input_size) - 1)
        chosen = labelled[rng.integers(len(labelled))]
        jitter = (rng.random(2) * 2 - 1) * CROP_JITTER * self.crop
        return xy[chosen][learnt[chosen]].mean(axis=0) + jitter


class BottomUpTask(ABC):
    """What the two bottom-up tasks share: the dataset, metadata and the validation; each task
    gives its codecs, targets, decoding and the copy of a top-down network's weights."""

    name = ""
    init_may_differ: tuple[str, ...] = ()
    config: Any

    def __init__(self, train: CocoSet, val: CocoSet | None, *, augmentation: Augmentation, seed: int):
        self.train_data, self.val_data = train, val
        self._codecs: dict[tuple[int, int], Any] = {}
        self.keypoint_names = train.keypoint_names
        self.train_set = FullFrameDataset(
            train,
            self.config.classes,
            self.config.input_size,
            self.encode,
            augmentation=augmentation,
            seed=seed,
            crop=self.config.train_crop,
        )
        self.sigmas = load_aircraft(self.config.classes[0]).sigmas

    def codecs(self, size: tuple[int, int] | None = None) -> Any:
        """The target codecs of an image of ``size`` (W, H; default: the input's), made once per
        size by :meth:`make_codecs` (training crops and whole frames differ)."""
        size = tuple(size or self.config.input_size)
        if size not in self._codecs:
            self._codecs[size] = self.make_codecs(size)
        return self._codecs[size]

    @abstractmethod
    def make_codecs(self, size: tuple[int, int]) -> Any:
        """The task's target codecs for an image of ``size`` (W, H) px."""

    @abstractmethod
    def encode(
        self,
        keypoints: np.ndarray,
        learnt: np.ndarray,
        classes: np.ndarray,
        size: tuple[int, int] | None = None,
    ) -> dict[str, np.ndarray]:
        """The training targets of one image of ``size`` (W, H; default the network's input) px."""
        ...

    @abstractmethod
    def decode(self, outputs: dict[str, torch.Tensor], index: int) -> Instances:
        """Image ``index`` of a forward pass → its decoded instances, before any selection."""
        ...

    @abstractmethod
    def copy_topdown(self, model: nn.Module, state_dict: dict[str, torch.Tensor]) -> None:
        """Write a top-down hrnet's weights into ``model`` (the model module's ``start_from_topdown``)."""
        ...

    def start_from_backbone(self, model: nn.Module, path: str) -> None:
        """Start ``model`` from the top-down ``hrnet`` checkpoint at ``path`` (``--init-backbone``,
        :meth:`copy_topdown`); another model, another backbone or another keypoint count is a
        one-line error."""
        saved = load_checkpoint(path, "hrnet")
        backbone = saved.config.get("backbone")
        if backbone != self.config.backbone:
            raise PatriotError(
                f"--init-backbone {path}: its backbone is {backbone!r}, this {self.name}'s {self.config.backbone!r}"
            )
        try:
            self.copy_topdown(model, saved.state_dict)
        except (ValueError, KeyError) as exc:
            raise PatriotError(f"--init-backbone {path}: {exc}") from None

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
        px; labelled keypoints (m, k, 3) per frame), and what choosing them found, to log: sweep
        ``min_score`` (:mod:`patriot.training.selection_sweep`) and select at the best F1's."""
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

    def metadata(self) -> dict[str, Any]:
        return {
            "classes": list(self.config.classes),
            "keypoints": self.keypoint_names,
            "data": data_record(self.train_data, self.val_data),
        }

    def final_config(self, model_config: Any, metrics: dict[str, Any]) -> Any:
        """The trained config with the ``min_score`` the last validation chose."""
        if "selection_min_score" not in metrics:
            return model_config
        return dataclasses.replace(model_config, selection_min_score=float(metrics["selection_min_score"]))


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
    init_may_differ = ("confidence_loss", "selection_min_score", "train_crop")  # training choices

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
        super().__init__(train, val, augmentation=augmentation, seed=seed)

    @property
    def codec(self) -> FieldCodec:
        """The field codec of the whole input frame."""
        return self.codecs()

    def make_codecs(self, size: tuple[int, int]) -> FieldCodec:
        c = self.config
        return FieldCodec(size, c.stride, c.skeleton, c.sigmas, c.radius)

    def encode(
        self,
        keypoints: np.ndarray,
        learnt: np.ndarray,
        classes: np.ndarray,
        size: tuple[int, int] | None = None,
    ) -> dict[str, np.ndarray]:
        """CIF per class (C·k, 4, H, W) and the class-agnostic CAF (e, 7, H, W)."""
        codec = self.codecs(size)
        cifs = []
        _, caf = codec.encode(keypoints, learnt)
        for class_index in range(len(self.config.classes)):
            mine = classes == class_index
            cif, _ = codec.encode(keypoints[mine], learnt[mine])
            cifs.append(cif)
        return {"cif": np.concatenate(cifs), "caf": caf}

    def decode(self, outputs: dict[str, torch.Tensor], index: int) -> Instances:
        return decode_pifpaf(outputs, index, self.config, selection=None)

    def copy_topdown(self, model: nn.Module, state_dict: dict[str, torch.Tensor]) -> None:
        start_pifpaf_from_topdown(model, state_dict)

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
    # training choices, not in the weights
    init_may_differ = ("heatmap_loss", "train_crop", "tag_weight", "tag_push", "selection_min_score")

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
        super().__init__(train, val, augmentation=augmentation, seed=seed)

    def make_codecs(self, size: tuple[int, int]) -> tuple[HeatmapCodec, HeatmapCodec]:
        """The (stride 4, stride 2) heatmap codecs."""
        return tuple(HeatmapCodec(size, stride, self.config.sigma) for stride in self.config.strides)

    def encode(
        self,
        keypoints: np.ndarray,
        learnt: np.ndarray,
        classes: np.ndarray,
        size: tuple[int, int] | None = None,
    ) -> dict[str, np.ndarray]:
        """Per-class heatmaps at both strides (C·k, ·, ·) and the tag indices of every aircraft."""
        low_codec, high_codec = self.codecs(size)
        low, high = [], []
        for class_index in range(len(self.config.classes)):
            mine = classes == class_index
            low.append(multi_instance_heatmaps(low_codec, keypoints[mine], learnt[mine]))
            high.append(multi_instance_heatmaps(high_codec, keypoints[mine], learnt[mine]))
        index, valid = tag_indices(low_codec, keypoints, learnt, self.config.max_instances)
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
        return decode_higherhrnet(outputs, index, self.config, selection=None)

    def copy_topdown(self, model: nn.Module, state_dict: dict[str, torch.Tensor]) -> None:
        start_higherhrnet_from_topdown(model, state_dict)

    def build_model(self) -> nn.Module:
        return HigherHRNet(self.config)

    def loss(
        self, model: nn.Module, batch: Any, device: torch.device
    ) -> tuple[torch.Tensor, dict[str, float]]:
        outputs = model(batch["image"].to(device))
        targets = {
            k: batch[k].to(device) for k in ("heatmaps_low", "heatmaps_high", "tag_index", "tag_valid")
        }
        config = self.config
        return higherhrnet_loss(outputs, targets, config.tag_weight, config.heatmap_loss, config.tag_push)
