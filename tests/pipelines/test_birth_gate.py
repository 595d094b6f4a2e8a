"""A new aircraft only one camera's keypoints say is there is born only where some type's fit
explains them (:mod:`patriot.geometry.fit_acceptance`, :mod:`patriot.pipelines.solving` step 5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from patriot.assets import load_aircraft
from patriot.geometry.deck_pose_batch import DeckPoseProblem, solve_deck_poses, weighted_residuals
from patriot.geometry.fit_acceptance import (
    KEYPOINT_SIGMA_PX,
    REFERENCE_WIDTH_PX,
    fit_acceptance,
    model_error_variance,
)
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


def off_model_set(rig, rng, length_scale: float, span_scale: float):
    """The folded F/A-18's keypoints as a real airframe puts them: its model stretched by
    ``length_scale`` along and ``span_scale`` across (the renderer's airframe departures), seen
    by the camera that sees most of them, with the network's noise at confidence 0.7 (the gate's
    own σ: :data:`KEYPOINT_SIGMA_PX` at 960 px, scaled to the camera's width)."""
    model = load_aircraft("fa18").points("folded") * np.array([length_scale, span_scale, 1.0])
    x, y, yaw = TRUTH
    views = observe_keypoints(rig, model, x, y, math.radians(yaw), noise_px=0.0, rng=rng, min_visible=10)
    view = max(views, key=lambda o: np.count_nonzero(o.weights))
    seen = view.weights > 0
    pixels = np.nan_to_num(view.pixels)
    noise_px = KEYPOINT_SIGMA_PX * view.camera.width / REFERENCE_WIDTH_PX
    pixels[seen] += rng.normal(0.0, noise_px / math.sqrt(0.7), size=(int(seen.sum()), 2))
    return Keypoints(view.camera.name, "fa18", pixels, np.where(seen, 0.7, 0.0), "det"), {
        c.name: c for c in rig
    }


SOLVES = 40


def test_an_airframe_a_few_per_cent_off_its_model_is_still_an_aircraft(rig):
    """An airframe 3.5 % longer and 3 % wider than its type's model (the renderer's perturbed
    airframes reach 2–4 %), seen by one camera (pano_4, the aircraft ~450 px long) at the gate's
    own keypoint noise, solved with the nominal model 40 times: with the model's own error in
    the test its fit explains its keypoints as often as a nominal airframe's does; without it
    (``model_error_px2`` left out) one in ten is refused. Keypoints scattered 12 px about it are
    still refused every time (far more than a few per cent of the aircraft's size)."""
    rng = np.random.default_rng(5)
    nominal = load_aircraft("fa18").points("folded")
    with_error = without_error = 0
    for _ in range(SOLVES):
        keypoints, cameras = off_model_set(rig, rng, 1.035, 1.03)
        observation = _observation(keypoints, cameras)
        problem = DeckPoseProblem([observation], nominal)
        (solution,) = solve_deck_poses([problem])
        inliers = solution.inlier_mask[0][observation.used]
        residuals = weighted_residuals(problem, solution)
        width = observation.camera.width
        error = model_error_variance(
            observation.pixels[observation.used], observation.weights[observation.used]
        )
        with_error += fit_acceptance(residuals, inliers, width, model_error_px2=error).explained
        without_error += fit_acceptance(residuals, inliers, width).explained
    # with the model's error: refused at the false-alarm rate (0.1 %), so all 40 pass (one
    # tolerated for a borderline solve); without it 4 of 40 are refused (at most 37 pass here)
    assert with_error >= SOLVES - 1
    assert without_error <= SOLVES - 3

    reported, fused = detections_over_steps(rig, 12.0, 0.35)
    assert all(pose.type_evidence.unexplained for pose in fused) and not any(reported)


def test_the_model_error_grows_with_the_distance_from_the_centre():
    """Keypoints 10 and 100 px from their centroid at confidence 1: the model error's variance is
    (3 % × distance)², 0.09 and 9 px²; at confidence 0.5 half that (the residuals' weighting)."""
    pixels = np.array([[110.0, 0.0], [90.0, 0.0], [200.0, 0.0], [0.0, 0.0]])
    variance = model_error_variance(pixels, np.ones(4))
    assert variance == pytest.approx([0.09, 0.09, 9.0, 9.0])
    assert model_error_variance(pixels, np.full(4, 0.5)) == pytest.approx(variance / 2)
