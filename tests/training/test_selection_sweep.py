"""The validation sweep of the instance selection's min_score: scored against labelled boxes,
one to one, and the chosen threshold follows the network's confidence scale."""

from __future__ import annotations

import numpy as np
import pytest

from patriot.models.instance_selection import SelectionOptions
from patriot.training.selection_sweep import (
    MIN_SCORE_GRID,
    best_point,
    labelled_boxes,
    right_instances,
    sweep_min_score,
)

K = 17


def aircraft_at(x0: float, y0: float, size: float, visible: int = K) -> np.ndarray:
    """(k, 3) labelled keypoints spread over a size × size/2 box, the first ``visible`` with v = 2."""
    u = np.linspace(0.0, 1.0, K)
    points = np.column_stack([x0 + size * u, y0 + size / 2 * (u * 7 % 1.0), np.full(K, 2.0)])
    points[[0, -1], 1] = [y0, y0 + size / 2]  # the box corners are reached
    points[visible:, 2] = 0.0
    return points


def instance_like(truth: np.ndarray, score: float, found: int = K) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints (k, 2) of a labelled aircraft and confidences (k,) giving the instance score ``score``
    (the sum over the k types / k) with ``found`` keypoints."""
    confidence = np.zeros(K)
    confidence[:found] = score * K / found
    return truth[:, :2].copy(), confidence


def frame(truths: list[np.ndarray], instances: list[tuple[np.ndarray, np.ndarray]]):
    keypoints = np.stack([xy for xy, _ in instances]) if instances else np.zeros((0, K, 2))
    confidence = np.stack([c for _, c in instances]) if instances else np.zeros((0, K))
    return keypoints, confidence, np.stack(truths)


def test_labelled_boxes_need_enough_visible_keypoints():
    boxes = labelled_boxes(np.stack([aircraft_at(10, 20, 100), aircraft_at(300, 20, 50, visible=3)]), 4)
    np.testing.assert_allclose(boxes, [[10, 20, 110, 70]])


def test_right_instances_are_one_to_one():
    truth = np.array([[0, 0, 10, 10], [100, 0, 110, 10]], dtype=float)
    kept = np.array([[0, 0, 10, 10], [1, 1, 10, 10], [100, 0, 104, 10]], dtype=float)  # IoU 1, 0.81, 0.4
    assert right_instances(kept, truth) == 2  # the second copy of the first aircraft is false
    assert right_instances(kept[2:], truth, iou=0.5) == 0
    assert right_instances(kept[:0], truth) == 0


@pytest.mark.parametrize("scale", [1.0, 0.3])  # a balanced-BCE network, and one scoring like the focal loss
def test_the_chosen_min_score_separates_aircraft_from_fragments_on_the_networks_own_scale(scale):
    a, b = aircraft_at(0, 0, 120), aircraft_at(400, 100, 80)
    frames = []
    for shift in range(4):
        fragment_a = instance_like(aircraft_at(shift, 0, 120), 0.3 * scale, found=5)  # a few keypoints of a
        fragment_far = instance_like(aircraft_at(700, 300, 40), 0.25 * scale, found=6)  # nothing there
        frames.append(
            frame(
                [a, b],
                [instance_like(a, 0.8 * scale), instance_like(b, 0.6 * scale), fragment_a, fragment_far],
            )
        )
    points = sweep_min_score(frames, SelectionOptions(nms_iou=0.99))
    assert [p.min_score for p in points] == list(MIN_SCORE_GRID)
    best = best_point(points)
    assert 0.3 * scale < best.min_score <= 0.6 * scale
    assert best.recall == 1.0 and best.false_per_frame == 0.0 and best.f1 == 1.0
    loosest = points[0]  # 0.05 keeps the fragments too (unless they fall under it)
    if 0.25 * scale >= loosest.min_score:
        assert loosest.false_per_frame == 2.0 and loosest.recall == 1.0
