"""A new aircraft only one camera's keypoints say is there is born only where some type's fit
explains them (:mod:`patriot.geometry.fit_acceptance`, :mod:`patriot.pipelines.solving` step 5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from patriot.assets import load_aircraft
from patriot.geometry.deck_pose_batch import DeckPoseProblem, solve_deck_poses, weighted_residuals
from patriot.geometry.fit_acceptance import KEYPOINT_SIGMA_PX, fit_acceptance
from patriot.geometry.pose import KeypointObservation, observe_keypoints
from patriot.pipelines.runner import default_tracker
from patriot.pipelines.solving import solve_keypoint_sets
from patriot.records import DeckPose, Keypoints, TypeEvidence
from patriot.tracking import DeckTracker, TrackerConfig

TRUTH = (120.0, 8.0, 40.0)  # x m, y m, yaw deg of a folded F/A-18


def one_camera_set(rig, rng, noise_px: float, confidence: float) -> tuple[Keypoints, dict]:
    """The folded F/A-18's keypoints in the camera that sees most of them, each coordinate off by
    N(0, noise_px / √confidence) (a network's error at that confidence), no track seeding them."""
    model = load_aircraft("fa18").points("folded")
    x, y, yaw = TRUTH
    views = observe_keypoints(rig, model, x, y, math.radians(yaw), noise_px=0.0, rng=rng, min_visible=10)
    view = max(views, key=lambda o: np.count_nonzero(o.weights))
    seen = view.weights > 0
    pixels = np.nan_to_num(view.pixels)
    pixels[seen] += rng.normal(0.0, noise_px / math.sqrt(confidence), size=(int(seen.sum()), 2))
    keypoints = Keypoints(view.camera.name, "fa18", pixels, np.where(seen, confidence, 0.0), "det")
    return keypoints, {c.name: c for c in rig}


def test_keypoints_with_the_networks_noise_pass_at_about_the_false_alarm_rate(rig):
    """200 one-camera solves of keypoints drawn from the noise model itself (σ = 3 px / √0.6):
    the chi-square of the solved pose's inliers is refused at the false-alarm rate (0.1 %), so at
    most 2 of the 200 (P(more than 2 | 0.1 %) < 0.2 %; the fitted pose takes three degrees of
    freedom, which the test's law accounts for)."""
    rng = np.random.default_rng(11)
    model = load_aircraft("fa18").points("folded")
    problems = []
    for _ in range(200):
        keypoints, cameras = one_camera_set(rig, rng, KEYPOINT_SIGMA_PX, 0.6)
        observation = _observation(keypoints, cameras)
        problems.append(DeckPoseProblem([observation], model))
    refused = 0
    for problem, solution in zip(problems, solve_deck_poses(problems), strict=True):
        assert solution.success
        inliers = solution.inlier_mask[0][problem.observations[0].used]
        width = problem.observations[0].camera.width
        refused += not fit_acceptance(weighted_residuals(problem, solution), inliers, width).explained
    assert refused <= 2, refused


def _observation(keypoints: Keypoints, cameras: dict) -> KeypointObservation:
    pixels = np.where(keypoints.confidence[:, None] > 0, keypoints.xy, np.nan)
    return KeypointObservation(cameras[keypoints.camera], pixels, keypoints.confidence.copy())


def test_the_noise_scales_with_the_image_width():
    """The same residuals are 4× the chi-square at 960 px wide as at 1920 (σ doubles)."""
    residuals, inliers = np.full((12, 2), 5.0), np.ones(12, dtype=bool)
    low, high = fit_acceptance(residuals, inliers, 960), fit_acceptance(residuals, inliers, 1920)
    assert low.chi_square == pytest.approx(4.0 * high.chi_square)
    assert low.dof == high.dof == 21
    assert not low.explained and high.explained
    with pytest.raises(ValueError, match="inlier"):
        fit_acceptance(residuals, inliers[:5], 960)


def detections_over_steps(rig, noise_px: float, confidence: float, steps: int = 8):
    """The run's tracker fed one solve a step of the one-camera set (fresh noise each step)."""
    rng = np.random.default_rng(3)
    tracker = default_tracker()
    reported, fused_poses = [], []
    for step in range(steps):
        keypoints, cameras = one_camera_set(rig, rng, noise_px, confidence)
        fused, _ = solve_keypoint_sets([keypoints], cameras, priors=tracker.predictions(0.2 * step))
        fused_poses += fused
        reported.append(tracker.update(0.2 * step, fused))
    return reported, fused_poses


def test_a_one_camera_group_no_type_explains_starts_no_track(rig):
    """Keypoints scattered 12 px (× 1/√0.35) about a folded F/A-18's (a box on something no model
    is: every type fits them at tens of pixels RMS), confidence 0.35, over the run's birth
    confidence (0.3): each step's pose is unexplained and no track is ever reported. The same
    aircraft's keypoints at the network's own noise (3 px, confidence 0.7) are explained and its
    track is reported from the first step, at the true place."""
    reported, fused = detections_over_steps(rig, 12.0, 0.35)
    assert all(pose.type_evidence.unexplained for pose in fused)
    assert all(min(fit.rms_px for fit in pose.type_evidence.fits) > 8.0 for pose in fused)
    assert not any(reported)

    reported, fused = detections_over_steps(rig, KEYPOINT_SIGMA_PX, 0.7)
    assert not any(pose.type_evidence.unexplained for pose in fused)
    assert all(len(poses) == 1 for poses in reported)
    last = reported[-1][0]
    assert last.class_name == "fa18"
    assert math.hypot(last.x - TRUTH[0], last.y - TRUTH[1]) < 0.5  # 3 px noise on one camera


def _pose(x: float, confidence: float, unexplained: bool) -> DeckPose:
    cov = np.diag([0.2**2, 0.2**2, math.radians(1.0) ** 2])
    evidence = TypeEvidence(votes=(("fa18", confidence),), unexplained=unexplained)
    return DeckPose("d", "fa18", x, 0.0, 0.0, confidence, cov, type_evidence=evidence)


def test_an_unexplained_detection_keeps_a_track_but_never_starts_one():
    """The tracker takes an unexplained detection as a low-confidence one whatever its
    confidence (ByteTrack): at 0.9 it starts no track in 10 steps, while a track already
    confirmed is kept by it (measured, not coasting)."""
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True))
    assert not any(tracker.update(0.1 * step, [_pose(100.0, 0.9, True)]) for step in range(10))
    assert tracker.tracks == []

    tracker = DeckTracker(TrackerConfig(confirm_at_start=True))
    (born,) = tracker.update(0.0, [_pose(100.0, 0.9, False)])
    for step in range(1, 10):
        (kept,) = tracker.update(0.1 * step, [_pose(100.0, 0.9, True)])
        assert kept.id == born.id and kept.predicted is False
