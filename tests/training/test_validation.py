"""Validation metrics through pycocotools: perfect predictions score 1, and the keypoint file's
per-keypoint sigmas are what the OKS uses."""

from __future__ import annotations

import numpy as np
import pytest

from patriot.assets import load_aircraft
from patriot.data.coco_dataset import load_coco
from patriot.evaluation.coco_scores import bbox_map, keypoint_ap, pixel_errors
from tests.models.tiny import toy_dataset


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    return load_coco(toy_dataset(tmp_path_factory.mktemp("toy") / "ds"))


def truth_results(toy, noise_px: float = 0.0, seed: int = 0):
    rng = np.random.default_rng(seed)
    boxes, keypoints = [], []
    for image_id, image_annotations in toy.annotations.items():
        for ann in image_annotations:
            boxes.append(
                {"image_id": image_id, "category_id": ann["category_id"], "bbox": ann["bbox"], "score": 0.9}
            )
            if ann["num_keypoints"]:
                triples = np.asarray(ann["keypoints"], dtype=float).reshape(-1, 3)
                triples[:, :2] += rng.normal(0, noise_px, (len(triples), 2))
                triples[:, 2] = 1.0
                keypoints.append(
                    {
                        "image_id": image_id,
                        "category_id": ann["category_id"],
                        "keypoints": triples.ravel().tolist(),
                        "score": 0.9,
                    }
                )
    return boxes, keypoints


def test_truth_as_predictions_scores_one(toy):
    boxes, keypoints = truth_results(toy)
    ids = sorted(toy.images)
    assert bbox_map(toy, ids, boxes)["bbox_AP"] == pytest.approx(1.0)
    assert bbox_map(toy, ids, boxes[1:])["bbox_AP"] < 1.0  # a missed object costs
    assert keypoint_ap(toy, ids, keypoints, load_aircraft("fa18").sigmas)["oks_AP"] == pytest.approx(1.0)
    assert bbox_map(toy, ids, [])["bbox_AP"] == 0.0


def test_oks_uses_the_given_sigmas(toy):
    _, keypoints = truth_results(toy, noise_px=1.5)
    ids = sorted(toy.images)
    sigmas = load_aircraft("fa18").sigmas
    tight = keypoint_ap(toy, ids, keypoints, sigmas)["oks_AP"]
    loose = keypoint_ap(toy, ids, keypoints, 3 * sigmas)["oks_AP"]
    assert tight < loose <= 1.0


def test_pixel_error_summary():
    summary = pixel_errors(np.array([0.0, 1.0, 2.0, 3.0, 10.0]))
    assert summary == {"px_median": 2.0, "px_p95": pytest.approx(8.6), "px_mean": 3.2}
    assert pixel_errors(np.array([]))["px_median"] is None
