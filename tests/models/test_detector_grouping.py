"""The detector's grouped class scores (``DetectorConfig.grouped_classes``) against torchvision's
own ``RoIHeads.postprocess_detections``: a group of one class is torchvision's per-class rule
exactly, and a region whose probability splits over the group's classes is found once, at the
sum of their probabilities."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

from patriot.models.checkpoint import Checkpoint, load_model, save_checkpoint
from patriot.models.detector import DetectorConfig, build_detector, grouped_postprocess

from .tiny import TINY_DETECTOR

CLASSES = ("fa18", "e2", "mh60", "person")


def _heads(score_threshold: float = 0.05):
    model = build_detector(DetectorConfig(CLASSES, score_threshold=score_threshold))
    return model.roi_heads


def _random_inputs(seed: int, proposals: int = 40):
    generator = torch.Generator().manual_seed(seed)
    corner = torch.rand(proposals, 2, generator=generator) * 400
    size = 10 + torch.rand(proposals, 2, generator=generator) * 120
    boxes = torch.cat([corner, corner + size], dim=1)
    logits = torch.randn(proposals, len(CLASSES) + 1, generator=generator) * 2
    regression = torch.randn(proposals, 4 * (len(CLASSES) + 1), generator=generator) * 0.1
    return logits, regression, [boxes], [(480, 640)]


def _sorted(boxes: torch.Tensor, scores: torch.Tensor, labels: torch.Tensor) -> np.ndarray:
    rows = torch.cat([scores[:, None], labels[:, None].float(), boxes], dim=1).numpy()
    return rows[np.lexsort(rows.T[::-1])]


def test_a_group_of_one_class_is_torchvisions_per_class_rule():
    heads = _heads()
    for seed in range(3):
        logits, regression, proposals, shapes = _random_inputs(seed)
        expected = heads.postprocess_detections(logits, regression, proposals, shapes)
        got = grouped_postprocess(heads, logits, regression, proposals, shapes, group=[1])
        # The same float operations on the same tensors: equal to float32 rounding.
        np.testing.assert_allclose(
            _sorted(*[t[0] for t in got]), _sorted(*[t[0] for t in expected]), atol=1e-5
        )


def test_a_region_split_over_the_group_is_one_detection_at_the_summed_probability():
    heads = _heads(score_threshold=0.3)
    probabilities = torch.tensor([[0.5, 0.26, 0.04, 0.2, 0.0001]])  # background, fa18, e2, mh60, person
    logits = probabilities.log()
    regression = torch.zeros(1, 4 * 5)  # every class's box is the proposal itself
    proposals = [torch.tensor([[100.0, 100.0, 220.0, 180.0]])]
    per_class = heads.postprocess_detections(logits, regression, proposals, [(480, 640)])
    assert len(per_class[1][0]) == 0  # no type reaches 0.3 on its own
    boxes, scores, labels = (
        t[0] for t in grouped_postprocess(heads, logits, regression, proposals, [(480, 640)], group=[1, 2, 3])
    )
    assert labels.tolist() == [1]  # the group's most probable class, F/A-18
    assert math.isclose(float(scores[0]), 0.5 / probabilities.sum().item(), rel_tol=1e-5)
    np.testing.assert_allclose(boxes[0].numpy(), proposals[0][0].numpy(), atol=1e-3)


def test_the_group_is_suppressed_as_one_class_and_the_others_are_kept():
    heads = _heads(score_threshold=0.05)
    # Two nearly equal proposals: the first mostly F/A-18, the second mostly MH-60 and a person.
    probabilities = torch.tensor([[0.1, 0.6, 0.0, 0.2, 0.1], [0.1, 0.2, 0.0, 0.4, 0.3]])
    proposals = [torch.tensor([[100.0, 100.0, 220.0, 180.0], [102.0, 101.0, 221.0, 181.0]])]
    regression = torch.zeros(2, 4 * 5)
    per_class = heads.postprocess_detections(probabilities.log(), regression, proposals, [(480, 640)])
    assert {1, 3} <= set(per_class[2][0].tolist())  # torchvision keeps an F/A-18 and an MH-60 box
    _, scores, labels = (
        t[0]
        for t in grouped_postprocess(
            heads, probabilities.log(), regression, proposals, [(480, 640)], group=[1, 2, 3]
        )
    )
    aircraft = [float(s) for s, label in zip(scores, labels, strict=True) if int(label) in (1, 2, 3)]
    assert len(aircraft) == 1 and math.isclose(aircraft[0], 0.8, rel_tol=1e-5)
    assert int(labels[0]) == 1
    assert 4 in labels.tolist()  # the person is not an aircraft: it keeps its own box


def test_the_grouping_travels_in_the_checkpoint(tmp_path):
    config = dataclasses.replace(TINY_DETECTOR, grouped_classes=TINY_DETECTOR.class_names[:2])
    assert DetectorConfig.from_json(config.to_json()) == config
    older = {k: v for k, v in TINY_DETECTOR.to_json().items() if k != "grouped_classes"}
    assert DetectorConfig.from_json(older) == TINY_DETECTOR  # checkpoints written without the field
    torch.manual_seed(0)
    path = tmp_path / "detector.pt"
    save_checkpoint(
        path,
        Checkpoint(
            model_name="detector", config=config.to_json(), state_dict=build_detector(config).state_dict()
        ),
    )
    heads = load_model(path, "detector")[0].roi_heads
    classes = len(TINY_DETECTOR.class_names) + 1
    probabilities = torch.full((1, classes), 1e-4)
    probabilities[0, :3] = torch.tensor([0.5, 0.26, 0.24])  # background, then the grouped two
    proposals = [torch.tensor([[10.0, 10.0, 60.0, 40.0]])]
    heads.score_thresh = 0.3
    _, scores, labels = (
        t[0]
        for t in heads.postprocess_detections(
            probabilities.log(), torch.zeros(1, 4 * classes), proposals, [(120, 200)]
        )
    )
    assert labels.tolist() == [1]
    assert math.isclose(float(scores[0]), 0.5 / float(probabilities.sum()), rel_tol=1e-5)
