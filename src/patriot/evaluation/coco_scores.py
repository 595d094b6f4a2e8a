"""COCO metrics through pycocotools (training validation and the experiments): box mAP (``COCOeval(..., "bbox")``) and keypoint OKS AP
(``COCOeval(..., "keypoints")`` with the per-keypoint sigmas of the aircraft's keypoint file as
``params.kpt_oks_sigmas``), plus the keypoint pixel errors that the 0.5° requirement is about.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Sequence
from typing import Any

import numpy as np
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from patriot.data.coco_dataset import CocoSet

BBOX_NAMES = ("AP", "AP50", "AP75", "AP_small", "AP_medium", "AP_large")
KEYPOINT_NAMES = ("AP", "AP50", "AP75", "AP_medium", "AP_large")


def ground_truth(data: CocoSet, image_ids: Sequence[int], keypoints: bool) -> COCO:
    """A pycocotools COCO object of the given images' annotations (area = box area where absent,
    iscrowd 0; with ``keypoints`` only annotations with labelled keypoints keep them)."""
    images, annotations = [], []
    for image_id in image_ids:
        info = data.images[image_id]
        if "width" not in info or "height" not in info:
            height, width = data.read_image(image_id).shape[:2]
            info = {**info, "width": width, "height": height}
        images.append({"id": image_id, "width": info["width"], "height": info["height"]})
        for ann in data.annotations[image_id]:
            x, y, w, h = (float(v) for v in ann["bbox"])
            entry = {
                "id": ann["id"],
                "image_id": image_id,
                "category_id": ann["category_id"],
                "bbox": [x, y, w, h],
                "area": float(ann.get("area") or w * h),
                "iscrowd": int(ann.get("iscrowd", 0)),
            }
            if keypoints:
                raw = list(ann.get("keypoints") or [])
                entry["keypoints"] = raw
                entry["num_keypoints"] = int(sum(1 for v in raw[2::3] if v > 0))
            annotations.append(entry)
    coco = COCO()
    coco.dataset = {
        "images": images,
        "annotations": annotations,
        "categories": list(data.categories.values()),
    }
    with contextlib.redirect_stdout(io.StringIO()):
        coco.createIndex()
    return coco


def _evaluate(gt: COCO, results: list[dict[str, Any]], kind: str, sigmas: np.ndarray | None) -> np.ndarray:
    if not results:
        return np.zeros(10)
    with contextlib.redirect_stdout(io.StringIO()):
        detections = gt.loadRes(results)
        evaluator = COCOeval(gt, detections, kind)
        evaluator.params.imgIds = sorted(gt.getImgIds())
        if sigmas is not None:
            evaluator.params.kpt_oks_sigmas = np.asarray(sigmas, dtype=float)
        evaluator.evaluate()
        evaluator.accumulate()
        evaluator.summarize()
    return np.maximum(evaluator.stats, 0.0)  # COCOeval reports −1 where a size class has no object


def bbox_map(data: CocoSet, image_ids: Sequence[int], results: list[dict[str, Any]]) -> dict[str, float]:
    """COCO box AP (@[.5:.95], .5, .75, small/medium/large) of detection ``results``
    (dicts with image_id, category_id, bbox [x, y, w, h], score)."""
    stats = _evaluate(ground_truth(data, image_ids, keypoints=False), results, "bbox", None)
    return {f"bbox_{name}": round(float(stats[i]), 4) for i, name in enumerate(BBOX_NAMES)}


def keypoint_ap(
    data: CocoSet, image_ids: Sequence[int], results: list[dict[str, Any]], sigmas: np.ndarray
) -> dict[str, float]:
    """COCO keypoint OKS AP with per-keypoint ``sigmas`` (k,) of keypoint ``results`` (dicts with
    image_id, category_id, keypoints [x, y, score]×k, score)."""
    stats = _evaluate(ground_truth(data, image_ids, keypoints=True), results, "keypoints", sigmas)
    return {f"oks_{name}": round(float(stats[i]), 4) for i, name in enumerate(KEYPOINT_NAMES)}


def best_oks(
    data: CocoSet,
    image_ids: Sequence[int],
    results: list[dict[str, Any]],
    sigmas: np.ndarray,
    min_visible: int = 6,
    category_ids: Sequence[int] | None = None,
) -> list[float]:
    """Each labelled instance's OKS with its best-matching keypoint result of its image and
    category (0 where there is none), over the instances of ``category_ids`` (None: every
    category) with at least ``min_visible`` visible keypoints (COCO v = 2), in annotation order: the OKS matrices pycocotools'
    ``COCOeval.evaluate`` computes (``computeOks``, the same ``sigmas``, the 20 best-scored
    results of an image). The AP thresholds start at OKS 0.5; this says how far below them a
    network's keypoint sets lie."""
    gt = ground_truth(data, image_ids, keypoints=True)
    wanted = {
        ann["id"]
        for ann in gt.dataset["annotations"]
        if sum(1 for v in ann["keypoints"][2::3] if v == 2) >= min_visible
        and (category_ids is None or ann["category_id"] in category_ids)
    }
    best = {ann_id: 0.0 for ann_id in wanted}
    if results:
        with contextlib.redirect_stdout(io.StringIO()):
            evaluator = COCOeval(gt, gt.loadRes(results), "keypoints")
            evaluator.params.imgIds = sorted(gt.getImgIds())
            evaluator.params.kpt_oks_sigmas = np.asarray(sigmas, dtype=float)
            evaluator.evaluate()
        for (image_id, category_id), ious in evaluator.ious.items():
            if len(ious) == 0:
                continue
            for j, ann in enumerate(evaluator._gts[image_id, category_id]):
                if ann["id"] in best:
                    best[ann["id"]] = max(best[ann["id"]], float(np.max(np.asarray(ious)[:, j])))
    order = [ann["id"] for ann in gt.dataset["annotations"] if ann["id"] in best]
    return [round(best[ann_id], 4) for ann_id in order]


def pixel_errors(errors: np.ndarray) -> dict[str, float | None]:
    """Median, 95th percentile and mean of keypoint pixel errors (visible keypoints only)."""
    errors = np.asarray(errors, dtype=float)
    if errors.size == 0:
        return {"px_median": None, "px_p95": None, "px_mean": None}
    return {
        "px_median": round(float(np.median(errors)), 4),
        "px_p95": round(float(np.percentile(errors, 95)), 4),
        "px_mean": round(float(errors.mean()), 4),
    }
