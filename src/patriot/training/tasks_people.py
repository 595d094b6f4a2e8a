"""The people detector (:mod:`patriot.models.people`) as a
:class:`~patriot.training.engine.TrainingTask`.

Loss (CenterNet, "Objects as Points"): the penalty-reduced pixel-wise focal loss on the centre
heatmap (α = 2, β = 4, summed over cells and divided by the number of people), plus the L1 loss of
the box head at each person's peak cell (log width, log height, sub-cell offset; weight
``BOX_LOSS_WEIGHT``).

Validation, on whole frames of the validation set at the network's input width: COCO box AP of the
person class (pycocotools, :func:`patriot.evaluation.coco_scores.bbox_map`) and, over a ladder of
scores, the recall (truth boxes matched one-to-one at IoU ≥ ``MATCH_IOU``, SciPy's Hungarian
``linear_sum_assignment`` on torchvision's ``ops.box_iou``), the unmatched detections per frame and
F1. At the end of training the score of the best F1 on validation becomes the configuration's
``score_threshold`` (the pipelines' default).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import torch
import torchvision
from scipy.optimize import linear_sum_assignment
from torch import nn
from tqdm import tqdm

from patriot.data.augment import Augmentation
from patriot.data.coco_dataset import CocoSet
from patriot.data.people import PeopleWindowDataset, person_boxes
from patriot.errors import PatriotError
from patriot.evaluation.coco_scores import bbox_map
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
    people = {k: c for k, c in data.categories.items() if c["name"] == PERSON}
    annotations = {i: [a for a in anns if a["category_id"] in people] for i, anns in data.annotations.items()}
    return CocoSet(data.root, data.coco, data.images, annotations, people, data.cameras)


class PeopleTask:
    name = "people"
    init_may_differ = ("score_threshold", "input_width", "max_detections")  # not in the weights

    def __init__(
        self,
        train: CocoSet,
        val: CocoSet | None = None,
        *,
        config: PeopleConfig | None = None,
        augmentation: Augmentation = PEOPLE_AUGMENTATION,
        seed: int = 0,
    ):
        for data in (train, val):
            if data is not None and not any(c["name"] == PERSON for c in data.categories.values()):
                raise PatriotError(f"{data.root}: no {PERSON!r} category to train the people detector on")
        if not any(len(person_boxes(train, i)) for i in train.images):
            raise PatriotError(f"{train.root}: no person boxes to train the people detector on")
        self.train_data, self.val_data = train, val
        self.config = config or PeopleConfig()
        self.train_set = PeopleWindowDataset(train, self.config, augmentation=augmentation, seed=seed)

    def model_config(self) -> PeopleConfig:
        return self.config

    def build_model(self) -> nn.Module:
        return build_people_detector(self.config)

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
        image_ids = spread(sorted(data.images), limit)
        category = next(k for k, c in data.categories.items() if c["name"] == PERSON)
        results, truths, founds = [], [], []
        model.eval()
        for image_id in tqdm(image_ids, desc="validate people", leave=False, disable=not progress):
            found = detect_people(model, self.config, {"frame": data.read_image(image_id)}, device, AP_FLOOR)
            found = found["frame"]
            truths.append(person_boxes(data, image_id))
            founds.append((found.boxes, found.confidence))
            for (x0, y0, x1, y1), score in zip(found.boxes, found.confidence, strict=True):
                results.append(
                    {
                        "image_id": int(image_id),
                        "category_id": category,
                        "bbox": [float(x0), float(y0), float(x1 - x0), float(y1 - y0)],
                        "score": float(score),
                    }
                )
        model.train()
        metrics: dict[str, Any] = {"val_on": "val" if self.val_data else "train"}
        metrics.update(bbox_map(person_only(data), image_ids, results))
        metrics.update(score_ladder(truths, founds))
        return metrics

    def metadata(self) -> dict[str, Any]:
        return {"classes": [PERSON], "keypoints": [], "data": data_record(self.train_data, self.val_data)}

    def final_config(self, model_config: PeopleConfig, metrics: dict[str, Any]) -> PeopleConfig:
        """The score of the best validation F1 becomes ``score_threshold``."""
        best = metrics.get("best_f1_score")
        return replace(model_config, score_threshold=float(best)) if best else model_config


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
