"""Instance selection after the bottom-up decoder: the paper's instance score, minimum keypoints,
keypoint-box NMS over every class together, the per-image cap; and decode_pifpaf applies it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from patriot.models.instance_selection import (
    SelectionOptions,
    box_iou,
    instance_scores,
    keypoint_boxes,
    select_indices,
    select_instances,
)
from patriot.models.pifpaf import Instances, decode_pifpaf
from tests.data.aircraft_scene import overlapping_aircraft
from tests.models.bottomup_tiny import TINY_PIFPAF, TINY_SIZE

K = 17


def aircraft(x0: float, y0: float, width: float = 100.0, height: float = 40.0, seed: int = 0) -> np.ndarray:
    """(17, 2) px keypoints spread over a width × height box at (x0, y0)."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform([0, 0], [width, height], size=(K, 2)) + np.array([x0, y0])
    xy[0], xy[1] = [x0, y0], [x0 + width, y0 + height]  # the box's corners, exactly
    return xy


def confidences(found: int, value: float = 0.9) -> np.ndarray:
    conf = np.zeros(K)
    conf[:found] = value
    return conf


def instances(*items: tuple[str, np.ndarray, np.ndarray]) -> Instances:
    classes = [c for c, _, _ in items]
    keypoints = np.stack([np.where(conf[:, None] > 0, xy, np.nan) for _, xy, conf in items])
    confidence = np.stack([conf for _, _, conf in items])
    return Instances(classes, keypoints, confidence, confidence.max(axis=1))


def test_score_is_the_confidence_sum_over_every_keypoint_type():
    conf = np.array([confidences(17, 0.8), confidences(4, 1.0), np.zeros(K)])
    np.testing.assert_allclose(instance_scores(conf), [0.8, 4 / 17, 0.0])


def test_boxes_and_iou():
    xy = np.array([aircraft(10, 20, 100, 40)])
    conf = confidences(17)[None]
    box = keypoint_boxes(xy, conf)[0]
    np.testing.assert_allclose(box, [10, 20, 110, 60])
    others = np.array([[10, 20, 110, 60], [60, 20, 160, 60], [500, 500, 600, 540]], float)
    np.testing.assert_allclose(box_iou(box, others), [1.0, 50 * 40 / (2 * 4000 - 50 * 40), 0.0])
    assert np.isnan(keypoint_boxes(xy, np.zeros((1, K)))).all()


def test_a_fragment_and_another_class_copy_of_one_aircraft_go_two_aircraft_stay():
    whole = aircraft(100, 100, seed=1)
    copy = whole + 3.0  # the same aircraft decoded again by another class's CIF
    other = aircraft(400, 100, seed=2)
    found = instances(
        ("fa18", whole, confidences(17, 0.95)),
        ("e2", copy, confidences(17, 0.9)),
        ("fa18", other, confidences(16, 0.9)),
        ("mh60", whole, confidences(5, 1.0)),  # a fragment: few keypoints, each confident
    )
    kept = select_instances(found, SelectionOptions(min_score=0.0))
    assert kept.classes == ["fa18", "fa18"]
    np.testing.assert_allclose(kept.keypoints[0], found.keypoints[0])
    np.testing.assert_allclose(kept.scores, [0.95, 0.9 * 16 / 17])


def test_overlapping_aircraft_below_the_nms_iou_both_stay():
    keypoints, visible = overlapping_aircraft()  # three F/A-18s whose image boxes overlap
    conf = np.where(visible, 0.9, 0.0)
    boxes = keypoint_boxes(keypoints, conf)
    overlap = max(box_iou(boxes[i], boxes[[j]])[0] for i in range(3) for j in range(3) if i != j)
    keep = select_indices(keypoints, conf, SelectionOptions(min_score=0.0, nms_iou=overlap + 0.01))
    assert sorted(keep) == [0, 1, 2]
    assert len(select_indices(keypoints, conf, SelectionOptions(min_score=0.0, nms_iou=overlap))) < 3


def test_minimum_keypoints_minimum_score_and_cap():
    items = [("fa18", aircraft(200 * i, 0, seed=i), confidences(17 - i, 0.9)) for i in range(5)]
    found = instances(*items, ("fa18", aircraft(0, 300), confidences(3, 1.0)))
    assert len(select_instances(found, SelectionOptions(min_score=0.0, min_keypoints=4)).classes) == 5
    assert len(select_instances(found, SelectionOptions(min_score=0.0, min_keypoints=3)).classes) == 6
    kept = select_instances(found, SelectionOptions(min_score=0.9 * 15 / 17))  # 17, 16, 15 found
    assert len(kept.classes) == 3 and (np.diff(kept.scores) <= 0).all()
    assert len(select_instances(found, SelectionOptions(min_score=0.0, max_instances=2)).classes) == 2


def test_no_instances():
    empty = Instances([], np.zeros((0, K, 2)), np.zeros((0, K)), np.zeros(0))
    kept = select_instances(empty)
    assert kept.classes == [] and kept.keypoints.shape == (0, K, 2) and kept.scores.shape == (0,)


def test_decode_pifpaf_selects_and_none_gives_the_raw_decoder():
    shape = (len(TINY_PIFPAF.classes) * 17, 5, TINY_SIZE[1] // 8, TINY_SIZE[0] // 8)
    generator = torch.Generator().manual_seed(0)
    outputs = {
        "cif": torch.randn((1, *shape), generator=generator) * 2,
        "caf": torch.randn((1, len(TINY_PIFPAF.skeleton), 9, *shape[-2:]), generator=generator) * 2,
    }
    raw = decode_pifpaf(outputs, 0, TINY_PIFPAF, selection=None)
    loose = SelectionOptions(min_keypoints=1, min_score=0.0, nms_iou=1.01, max_instances=10**6)
    assert len(decode_pifpaf(outputs, 0, TINY_PIFPAF, selection=loose).classes) == len(raw.classes)
    chosen = decode_pifpaf(outputs, 0, TINY_PIFPAF)
    assert len(chosen.classes) <= len(raw.classes)
    np.testing.assert_allclose(chosen.scores, instance_scores(chosen.confidence))
    # by default the checkpoint's own threshold (set from its validation) applies
    for min_score in (0.0, 0.2, 1.0):
        config = dataclasses.replace(TINY_PIFPAF, selection_min_score=min_score)
        expected = decode_pifpaf(outputs, 0, TINY_PIFPAF, selection=SelectionOptions(min_score=min_score))
        assert decode_pifpaf(outputs, 0, config).classes == expected.classes
    with pytest.raises(ValueError, match=r"instance selection must be .*'checkpoints'"):
        decode_pifpaf(outputs, 0, TINY_PIFPAF, selection="checkpoints")  # a typo fails at once
