"""Grouping pooled keypoints into aircraft by the deck geometry (pipelines/deck_grouping.py).

The reference keypoints are the model projected by OpenCV (cv2.projectPoints), independent of the
module's own projection; the candidates are those keypoints with pixel noise, pooled without
their instances, shuffled, with clutter around them."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from patriot.assets import load_aircraft, load_rig
from patriot.geometry.camera import Camera
from patriot.geometry.pose import planar_pose_to_deck
from patriot.pipelines.deck_grouping import (
    Candidates,
    GroupingOptions,
    candidates_from_instances,
    group_on_deck,
)

POSES = [(150.0, 5.0, math.radians(30.0)), (165.0, -8.0, math.radians(-120.0))]  # x m, y m, yaw


def opencv_projection(camera: Camera, points: np.ndarray) -> np.ndarray:
    pixels, _ = cv2.projectPoints(points, camera.rvec, camera.t, camera.K, camera.dist)
    return pixels.reshape(-1, 2)


@pytest.fixture(scope="module")
def scene():
    camera = next(c for c in load_rig("island") if c.name == "fixed_aft")
    aircraft = load_aircraft("fa18")
    truth = [
        opencv_projection(camera, planar_pose_to_deck(aircraft.points("spread"), *pose)) for pose in POSES
    ]
    inside = [((p >= 0) & (p < [camera.width, camera.height])).all(axis=1) for p in truth]
    assert all(i.sum() >= 12 for i in inside), "both aircraft should be in view"
    models = {wings: aircraft.points(wings) for wings in ("spread", "folded")}
    return camera, truth, models


def pooled(truth: list[np.ndarray], noise_px: float, clutter: int, seed: int = 0) -> Candidates:
    rng = np.random.default_rng(seed)
    k = len(truth[0])
    types = np.concatenate([np.arange(k)] * len(truth) + [rng.integers(0, k, clutter)])
    centre = np.mean(np.concatenate(truth), axis=0)
    pixels = np.concatenate(
        [t + rng.normal(0.0, noise_px, t.shape) for t in truth]
        + [centre + rng.normal(0.0, 150.0, (clutter, 2))]
    )
    confidence = np.concatenate([np.full(k * len(truth), 0.8), np.full(clutter, 0.5)])
    order = rng.permutation(len(types))
    return Candidates(types[order], pixels[order], confidence[order])


def test_two_aircraft_are_regrouped_from_a_shuffled_pool_with_clutter(scene):
    camera, truth, models = scene
    sets = group_on_deck(camera, pooled(truth, noise_px=1.0, clutter=20), models)
    assert len(sets) >= 2
    for true_pixels, pose in zip(truth, POSES, strict=True):
        errors = [
            np.linalg.norm(s.xy[s.confidence > 0] - true_pixels[s.confidence > 0], axis=1) for s in sets
        ]
        best = int(np.argmin([np.median(e) for e in errors]))
        found = sets[best]
        assert (found.confidence > 0).sum() >= 15  # nearly all 17 keypoints of that aircraft
        assert np.percentile(errors[best], 90) < 4.0  # and not the other's or the clutter's
        assert math.hypot(found.pose[0] - pose[0], found.pose[1] - pose[1]) < 1.5
        assert abs(math.remainder(found.pose[2] - pose[2], math.tau)) < math.radians(5.0)
    # the sets beyond the two aircraft are clutter, and weaker than both
    assert all(s.support < min(sets[0].support, sets[1].support) for s in sets[2:])


def test_instances_mixing_two_aircraft_come_apart(scene):
    """Decoded 'instances' that took half their keypoints from each aircraft (a CAF that has not
    learnt the association) are pooled and regrouped into the two aircraft."""
    camera, truth, models = scene
    k = len(truth[0])
    half = np.arange(k) < k // 2
    mixed = np.stack(
        [np.where(half[:, None], truth[0], truth[1]), np.where(half[:, None], truth[1], truth[0])]
    )
    sets = group_on_deck(camera, candidates_from_instances(mixed, np.ones((2, k))), models)
    assert len(sets) == 2
    for true_pixels in truth:
        assert min(np.abs(s.xy - true_pixels).max() for s in sets) < 1e-6


def test_too_few_or_too_weak_keypoints_make_no_aircraft(scene):
    camera, truth, models = scene
    few = Candidates(np.arange(4), truth[0][:4], np.ones(4))
    assert group_on_deck(camera, few, models, GroupingOptions(min_keypoints=5, min_support=0.0)) == []
    assert len(group_on_deck(camera, few, models, GroupingOptions(min_keypoints=4, min_support=0.0))) == 1
    faint = Candidates(np.arange(17), truth[0], np.full(17, 0.4))  # support ≤ 17 × 0.4 = 6.8
    assert group_on_deck(camera, faint, models, GroupingOptions(min_support=8.0)) == []
    assert len(group_on_deck(camera, faint, models, GroupingOptions(min_support=6.0))) == 1
    assert group_on_deck(camera, Candidates(np.zeros(0, int), np.zeros((0, 2)), np.zeros(0)), models) == []


def test_candidates_from_instances_skips_missing_keypoints():
    xy = np.array([[[1.0, 2.0], [np.nan, np.nan], [5.0, 6.0]]])
    candidates = candidates_from_instances(xy, np.array([[0.9, 0.0, 0.4]]))
    assert candidates.types.tolist() == [0, 2]
    assert candidates.pixels.tolist() == [[1.0, 2.0], [5.0, 6.0]]
    assert candidates.confidence.tolist() == [0.9, 0.4]
