"""The people detector (:mod:`patriot.models.people`) as a
:class:`~patriot.training.engine.TrainingTask`, for the person class alone or with the vehicle
classes (one heatmap channel each, the box head shared).

Loss (CenterNet, "Objects as Points"): the penalty-reduced pixel-wise focal loss on the centre
heatmap (α = 2, β = 4, summed over cells and channels and divided by the number of objects), plus
the L1 loss of the box head at each object's peak cell (log width, log height, sub-cell offset;
weight ``BOX_LOSS_WEIGHT``).

Validation, on whole frames of the validation set(s) at the network's input width, per class: COCO
box AP (pycocotools, :func:`patriot.evaluation.coco_scores.bbox_map`) and, over a ladder of scores,
the recall (truth boxes matched one-to-one at IoU ≥ ``MATCH_IOU``, SciPy's Hungarian
``linear_sum_assignment`` on torchvision's ``ops.box_iou``), the unmatched detections per frame and
F1; the person class's numbers at the top level, every other class's under ``classes``. At the end
of training the score of each class's best F1 on validation becomes its threshold
(``score_threshold`` for the person, ``class_score_thresholds`` for all: the pipelines' defaults).

``start_from``: a run may start from a detector with fewer classes (the shipped people-only one):
backbone, neck, box head and the heatmap head's hidden layer are loaded, and each output channel of
a class the start weights know; a new class's channel starts from the focal-loss prior.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torchvision
from scipy.optimize import linear_sum_assignment
from torch import nn
from tqdm import tqdm

from patriot.data.augment import Augmentation
from patriot.data.coco_dataset import CocoSet, concatenate_coco
from patriot.data.people import PeopleWindowDataset, class_boxes
from patriot.errors import PatriotError
from patriot.evaluation.coco_scores import bbox_map
from patriot.models.checkpoint import load_checkpoint, load_weights, plain
from patriot.models.people import PERSON, PeopleConfig, build_people_detector, detect_people
from patriot.training.tasks import data_record, spread, stack

PEOPLE_AUGMENTATION = Augmentation(scale=(0.7, 1.6), shift=0.0, rotation_deg=0.0, flip=0.5)
BOX_LOSS_WEIGHT = 1.0  # log sizes and offsets are both O(0.1–1) once learnt
MATCH_IOU = 0.3  # a 6 px tall box one pixel off has IoU ≈ 0.5: 0.3 is what "found" means at that size
SCORE_LADDER = (0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.6)
AP_FLOOR = 0.05  # the decoding score floor for AP (COCO ranks every detection)


def centre_focal_loss(logits: torch.Tensor, target: torch.Tensor, alpha: float = 2.0, beta: float = 4.0):
    """CenterNet's penalty-reduced focal loss: logits and Gaussian targets (B, 1, h, w) → scalar,
    summed over cells and divided by the count of peak cells (target 1; at least 1)."""
    probability = torch.sigmoid(logits.float()).clamp(1e-4, 1 - 1e-4)
    positive = target.eq(1).float()
    positive_loss = -torch.log(probability) * (1 - probability) ** alpha * positive
    negative_loss = -torch.log(1 - probability) * probability**alpha * (1 - target) ** beta * (1 - positive)
    return (positive_loss.sum() + negative_loss.sum()) / positive.sum().clamp(min=1.0)


def box_loss(box: torch.Tensor, index: torch.Tensor, target: torch.Tensor, mask: torch.Tensor):
    """L1 of the box head (B, 4, h, w) gathered at ``index`` (B, M) flat cells against ``target``
    (B, M, 4), over the ``mask`` (B, M) people → scalar (mean over people and the 4 values)."""
    batch, channels = box.shape[:2]
    gathered = box.float().reshape(batch, channels, -1).gather(2, index[:, None, :].expand(-1, channels, -1))
    error = (gathered.permute(0, 2, 1) - target).abs() * mask[..., None]
    return error.sum() / (4 * mask.sum()).clamp(min=1.0)


def match_boxes(truth: np.ndarray, found: np.ndarray, iou: float) -> np.ndarray:
    """(n,) bool: truth boxes (n, 4) matched one-to-one to ``found`` (m, 4) at IoU ≥ ``iou``
    (Hungarian assignment maximising IoU)."""
    hit = np.zeros(len(truth), dtype=bool)
    if len(truth) == 0 or len(found) == 0:
        return hit
    overlap = torchvision.ops.box_iou(torch.as_tensor(truth), torch.as_tensor(found)).numpy()
    rows, columns = linear_sum_assignment(-overlap)
    hit[rows[overlap[rows, columns] >= iou]] = True
    return hit


def person_only(data: CocoSet) -> CocoSet:
    """``data`` with its person category and annotations only (COCO AP of one class)."""
    return class_only(data, PERSON)


def class_only(data: CocoSet, class_name: str) -> CocoSet:
    """``data`` with the category ``class_name`` and its annotations only (COCO AP of one class)."""
    kept = {k: c for k, c in data.categories.items() if c["name"] == class_name}
    annotations = {i: [a for a in anns if a["category_id"] in kept] for i, anns in data.annotations.items()}
    return CocoSet(data.root, data.coco, data.images, annotations, kept, data.cameras)


def as_sets(data: CocoSet | list[CocoSet] | None) -> list[CocoSet]:
    if data is None:
        return []
    return [data] if isinstance(data, CocoSet) else list(data)


class PeopleTask:
    name = "people"
    init_may_differ = ("score_threshold", "input_width", "max_detections", "class_score_thresholds")

    def __init__(
        self,
        train: CocoSet | list[CocoSet],
        val: CocoSet | list[CocoSet] | None = None,
        *,
        config: PeopleConfig | None = None,
        augmentation: Augmentation = PEOPLE_AUGMENTATION,
        seed: int = 0,
    ):
        self.config = config or PeopleConfig()
        self.train_sets, self.val_sets = as_sets(train), as_sets(val)
        for data in (*self.train_sets, *self.val_sets):
            if not any(c["name"] == PERSON for c in data.categories.values()):
                raise PatriotError(f"{data.root}: no {PERSON!r} category to train the people detector on")
        self.train_data = concatenate_coco(self.train_sets)
        self.val_data = concatenate_coco(self.val_sets) if self.val_sets else None
        counts = box_counts(self.train_data, self.config.classes)
        missing = [name for name, n in counts.items() if n == 0]
        if missing:
            where = ", ".join(str(d.root) for d in self.train_sets)
            raise PatriotError(f"{where}: no {', '.join(missing)} boxes to train the people detector on")
        self.train_set = PeopleWindowDataset(
            self.train_data, self.config, augmentation=augmentation, seed=seed
        )

    def model_config(self) -> PeopleConfig:
        return self.config

    def build_model(self) -> nn.Module:
        return build_people_detector(self.config)

    def start_from(self, model: nn.Module, model_config: PeopleConfig, path: str | Path) -> None:
        """Load ``path``'s weights into the fresh ``model`` (see the module docstring): the same
        configuration but for ``init_may_differ`` and the classes, which may be fewer than this
        run's (not others); else a one-line error."""
        saved = load_checkpoint(path, self.name)
        saved_config = saved.model_config()
        ignored = (*self.init_may_differ, "classes")

        def shape(config: PeopleConfig) -> dict:
            return {k: v for k, v in plain(config.to_json()).items() if k not in ignored}

        if shape(saved_config) != shape(model_config):
            raise PatriotError(f"--init {path}: a {self.name} with another configuration than this run's")
        unknown = [c for c in saved_config.classes if c not in model_config.classes]
        if unknown:
            raise PatriotError(
                f"--init {path}: its class {', '.join(unknown)} is not among this run's classes"
            )
        state = {k: v.float() for k, v in saved.state_dict.items()}
        fresh = model.state_dict()
        for key in ("heatmap.2.weight", "heatmap.2.bias"):
            if key not in state or key not in fresh:
                raise PatriotError(f"{path}: weights do not fit the network (no {key})")
            rows = fresh[key].detach().clone()
            for old, name in enumerate(saved_config.classes):
                rows[model_config.classes.index(name)] = state[key][old]
            state[key] = rows
        load_weights(model, state, str(path))

    def collate(self, samples: list[Any]) -> Any:
        return stack(samples)

    def loss(
        self, model: nn.Module, batch: Any, device: torch.device
    ) -> tuple[torch.Tensor, dict[str, float]]:
        outputs = model(batch["image"].to(device))
        heatmap = centre_focal_loss(outputs["heatmap"], batch["heatmap"].to(device))
        boxes = box_loss(
            outputs["box"], batch["index"].to(device), batch["box"].to(device), batch["mask"].to(device)
        )
        loss = heatmap + BOX_LOSS_WEIGHT * boxes
        return loss, {"heatmap": float(heatmap.detach()), "box": float(boxes.detach())}

    @torch.no_grad()
    def validate(self, model: nn.Module, device: torch.device, limit: int, progress: bool) -> dict[str, Any]:
        data = self.val_data or self.train_data
        metrics: dict[str, Any] = {"val_on": "val" if self.val_data else "train"}
        metrics.update(
            validate_people(model, self.config, data, spread(sorted(data.images), limit), device, progress)
        )
        return metrics

    def metadata(self) -> dict[str, Any]:
        records = [data_record(d, None)["train"] for d in self.train_sets]
        vals = [data_record(d, None)["train"] for d in self.val_sets]
        data = data_record(self.train_sets[0], self.val_sets[0] if self.val_sets else None)
        if len(records) > 1 or len(vals) > 1:
            data = {"train": records, "val": vals or None}
        return {"classes": list(self.config.classes), "keypoints": [], "data": data}

    def final_config(self, model_config: PeopleConfig, metrics: dict[str, Any]) -> PeopleConfig:
        """The score of the best validation F1 becomes ``score_threshold`` (the person's) and, with
        more classes than the person, each class's own in ``class_score_thresholds`` (a class
        validation has no box of keeps the person's)."""
        best = metrics.get("best_f1_score")
        config = replace(model_config, score_threshold=float(best)) if best else model_config
        if len(config.classes) == 1:
            return config
        per_class = metrics.get("classes") or {}
        thresholds = tuple(
            float(config.score_threshold)
            if name == PERSON or not (per_class.get(name) or {}).get("best_f1_score")
            else float(per_class[name]["best_f1_score"])
            for name in config.classes
        )
        return replace(config, class_score_thresholds=thresholds)


@torch.no_grad()
def validate_people(
    model: nn.Module,
    config: PeopleConfig,
    data: CocoSet,
    image_ids: list[int],
    device: torch.device,
    progress: bool = False,
) -> dict[str, Any]:
    """The validation of the module docstring on ``image_ids`` of ``data``: the person class's box
    AP and score ladder at the top level, every other class's under ``classes``."""
    classes = config.classes
    category = {name: _category_id(data, name) for name in classes}
    results: dict[str, list[dict[str, Any]]] = {name: [] for name in classes}
    truths: dict[str, list[np.ndarray]] = {name: [] for name in classes}
    founds: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {name: [] for name in classes}
    was_training = model.training
    model.eval()
    for image_id in tqdm(image_ids, desc="validate people", leave=False, disable=not progress):
        found = detect_people(model, config, {"frame": data.read_image(image_id)}, device, AP_FLOOR)["frame"]
        boxes, labels = class_boxes(data, image_id, classes)
        found_names = np.array(found.class_names, dtype=object)
        for c, name in enumerate(classes):
            mine = found_names == name if len(found_names) else np.zeros(0, dtype=bool)
            truths[name].append(boxes[labels == c])
            founds[name].append((found.boxes[mine].reshape(-1, 4), found.confidence[mine]))
            for (x0, y0, x1, y1), score in zip(found.boxes[mine], found.confidence[mine], strict=True):
                results[name].append(
                    {
                        "image_id": int(image_id),
                        "category_id": category[name],
                        "bbox": [float(x0), float(y0), float(x1 - x0), float(y1 - y0)],
                        "score": float(score),
                    }
                )
    model.train(was_training)
    metrics: dict[str, Any] = {}
    metrics.update(bbox_map(person_only(data), image_ids, results[PERSON]))
    metrics.update(score_ladder(truths[PERSON], founds[PERSON]))
    others = {}
    for name in classes:
        if name == PERSON:
            continue
        ladder = score_ladder(truths[name], founds[name])
        ladder["boxes"] = ladder.pop("people")
        if ladder["boxes"] and category[name] is not None:
            ap = bbox_map(class_only(data, name), image_ids, results[name])
            ladder.update({"bbox_AP": ap["bbox_AP"], "bbox_AP50": ap["bbox_AP50"]})
        others[name] = ladder
    if others:
        metrics["classes"] = others
    return metrics


def _category_id(data: CocoSet, name: str) -> int | None:
    return next((k for k, c in data.categories.items() if c["name"] == name), None)


def box_counts(data: CocoSet, classes: tuple[str, ...]) -> dict[str, int]:
    """How many boxes of each of ``classes`` the data has (at least 1 px)."""
    counts = dict.fromkeys(classes, 0)
    for image_id in data.images:
        _, labels = class_boxes(data, image_id, classes)
        for c in labels:
            counts[classes[c]] += 1
    return counts


def score_ladder(truths: list[np.ndarray], founds: list[tuple[np.ndarray, np.ndarray]]) -> dict[str, Any]:
    """Recall, unmatched detections per frame and F1 at each score of ``SCORE_LADDER``; the best
    F1 and its score."""
    total = sum(len(t) for t in truths)
    ladder, best = [], (0.0, None)
    for score in SCORE_LADDER:
        hits = unmatched = 0
        for truth, (boxes, confidence) in zip(truths, founds, strict=True):
            kept = boxes[confidence >= score]
            matched = int(match_boxes(truth, kept, MATCH_IOU).sum())
            hits, unmatched = hits + matched, unmatched + len(kept) - matched
        recall = hits / total if total else 0.0
        precision = hits / (hits + unmatched) if hits + unmatched else 0.0
        f1 = 2 * recall * precision / (recall + precision) if recall + precision else 0.0
        ladder.append(
            {
                "score": score,
                "recall": round(recall, 4),
                "false_per_frame": round(unmatched / max(len(truths), 1), 3),
                "f1": round(f1, 4),
            }
        )
        if f1 > best[0]:
            best = (f1, score)
    return {"people": total, "ladder": ladder, "best_f1": round(best[0], 4), "best_f1_score": best[1]}
