"""Associative embedding: multi-instance heatmaps → peaks → grouping by tag (Hungarian) on the
projected keypoints of overlapping F/A-18s; the pull/push loss against a loop reference."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch

from patriot.data.codecs import HeatmapCodec
from patriot.data.tags import associative_embedding_loss, group_by_tags, multi_instance_heatmaps, tag_indices
from tests.data.aircraft_scene import IMAGE_SIZE, overlapping_aircraft
from tests.data.test_fields import match

HIGH = HeatmapCodec(IMAGE_SIZE, 2, 2.0)
LOW = HeatmapCodec(IMAGE_SIZE, 4, 2.0)


@pytest.fixture(scope="module")
def scene():
    keypoints, visible = overlapping_aircraft()
    return keypoints, visible, multi_instance_heatmaps(HIGH, keypoints, visible)


def ideal_tags(keypoints: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(k, h, w) tag maps at LOW's stride: each cell the tag of the aircraft whose keypoint of that
    type is nearest; values (n, k) the per-aircraft, per-keypoint tag."""
    width, height = LOW.heatmap_size
    ys, xs = np.mgrid[0:height, 0:width]
    cells = np.stack([xs, ys], -1).astype(float)
    tags = np.zeros((keypoints.shape[1], height, width), np.float32)
    for j in range(keypoints.shape[1]):
        centres = LOW.to_heatmap(keypoints[:, j])
        owner = np.linalg.norm(cells[None] - centres[:, None, None], axis=-1).argmin(axis=0)
        tags[j] = values[owner, j]
    return tags


def test_heatmap_round_trip_within_a_pixel_grouped_by_tag(scene):
    keypoints, visible, heatmaps = scene
    values = np.repeat(np.arange(len(keypoints), dtype=float)[:, None] * 3.0, keypoints.shape[1], axis=1)
    decoded, confidence, _ = group_by_tags(heatmaps, ideal_tags(keypoints, values), HIGH, LOW)
    assert len(decoded) == len(keypoints)
    owners = match(decoded, confidence, keypoints, visible)
    assert sorted(owners) == list(range(len(keypoints)))
    for xy, conf, owner in zip(decoded, confidence, owners, strict=True):
        assert ((conf > 0) == visible[owner]).all()
        assert np.linalg.norm(xy[visible[owner]] - keypoints[owner, visible[owner]], axis=1).max() < 1.0


def test_grouping_follows_the_tags_not_the_distance(scene):
    keypoints, _, heatmaps = scene
    values = np.repeat(np.arange(len(keypoints), dtype=float)[:, None] * 3.0, keypoints.shape[1], axis=1)
    values[[0, 1], 0] = values[[1, 0], 0]  # the two overlapping aircraft's noses swap tags
    decoded, _, _ = group_by_tags(heatmaps, ideal_tags(keypoints, values), HIGH, LOW)
    assert len(decoded) == len(keypoints)
    for xy in decoded:
        canopy_owner = np.linalg.norm(keypoints[:, 1] - xy[1], axis=1).argmin()
        nose_owner = np.linalg.norm(keypoints[:, 0] - xy[0], axis=1).argmin()
        expected = {0: 1, 1: 0}.get(int(canopy_owner), int(canopy_owner))
        assert nose_owner == expected


def reference_loss(
    tags: np.ndarray, keypoints: np.ndarray, visible: np.ndarray, push_loss: str
) -> tuple[float, float]:
    """The pull/push loss by loops: tags read at the nearest cell of each visible keypoint."""
    means, pull = [], []
    for xy, vis in zip(keypoints, visible, strict=True):
        cells = np.round(LOW.to_heatmap(xy[vis])).astype(int)
        read = np.array([tags[j, y, x] for j, (x, y) in zip(np.nonzero(vis)[0], cells, strict=True)])
        means.append(read.mean())
        pull.append(((read - read.mean()) ** 2).mean())

    def push_of(a: float, b: float) -> float:
        return math.exp(-0.5 * (a - b) ** 2) if push_loss == "exp" else max(0.0, 1.0 - abs(a - b))

    push = [push_of(a, b) for a, b in itertools.permutations(means, 2)]
    return float(np.mean(pull)), float(np.mean(push))


@pytest.mark.parametrize("push_loss", ["hinge", "exp"])
def test_pull_push_loss_matches_a_loop_reference(scene, rng, push_loss):
    keypoints, visible, _ = scene
    visible = visible.copy()
    visible[1, :5] = False
    tags = rng.normal(scale=0.6, size=(keypoints.shape[1], *LOW.heatmap_size[::-1])).astype(np.float32)
    index, valid = tag_indices(LOW, keypoints, visible, max_instances=5)
    pull, push = associative_embedding_loss(
        torch.from_numpy(tags)[None], torch.from_numpy(index)[None], torch.from_numpy(valid)[None], push_loss
    )
    expected_pull, expected_push = reference_loss(tags, keypoints, visible, push_loss)
    assert 0.0 < expected_push < 1.0  # pairs on both sides of the hinge's margin
    # both sides sum float32 tags in their own order (torch's vectorised reductions, NumPy's
    # pairwise ones): the 17 tags of an instance, then 5 instances or 20 pairs, each sum within
    # n·eps of its terms; the tags (|t| ≲ 2) are a few times their deviations from the mean, so
    # about 3·(17 + 20)·eps ≈ 1.3e-5 relative at worst. A wrong mean, weight or pair count is
    # a difference of percents.
    assert pull.item() == pytest.approx(expected_pull, rel=1e-4)
    assert push.item() == pytest.approx(expected_push, rel=1e-4)


def test_ideal_tags_have_no_pull_and_little_push(scene):
    keypoints, visible, _ = scene
    index, valid = tag_indices(LOW, keypoints, visible, max_instances=5)
    args = (torch.from_numpy(index)[None], torch.from_numpy(valid)[None])
    values = np.repeat(np.arange(len(keypoints), dtype=float)[:, None] * 3.0, keypoints.shape[1], axis=1)
    pull, push = associative_embedding_loss(torch.from_numpy(ideal_tags(keypoints, values))[None], *args)
    same_pull, same_push = associative_embedding_loss(
        torch.zeros(1, keypoints.shape[1], *LOW.heatmap_size[::-1]), *args
    )
    assert pull.item() == pytest.approx(0.0, abs=1e-9) and same_pull.item() == pytest.approx(0.0, abs=1e-9)
    assert push.item() < 0.02 and same_push.item() == pytest.approx(1.0)


def test_the_hinge_pushes_apart_tags_that_agree_where_the_exponential_does_not(scene, rng):
    """A fresh tag head starts with every instance's tags alike; there the exponential push has
    (almost) no gradient and the hinge a unit one."""
    keypoints, visible, _ = scene
    index, valid = tag_indices(LOW, keypoints, visible, max_instances=5)
    alike = rng.normal(scale=0.01, size=(keypoints.shape[1], *LOW.heatmap_size[::-1])).astype(np.float32)
    slopes = {}
    for push_loss in ("exp", "hinge"):
        tags = torch.from_numpy(alike)[None].requires_grad_(True)
        _, push = associative_embedding_loss(
            tags, torch.from_numpy(index)[None], torch.from_numpy(valid)[None], push_loss
        )
        push.backward()
        slopes[push_loss] = tags.grad.abs().sum().item()
    assert slopes["hinge"] > 20 * slopes["exp"]
    with pytest.raises(ValueError, match="push_loss"):
        associative_embedding_loss(
            torch.from_numpy(alike)[None], *map(torch.from_numpy, (index, valid)), "l2"
        )
