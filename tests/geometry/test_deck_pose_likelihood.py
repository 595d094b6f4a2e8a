"""The deck solver's likelihood of a solved pose, against an independent reference: OpenCV's
projection of the model and SciPy's Cauchy density of the solver's scale."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.stats import cauchy

from patriot.assets import load_aircraft
from patriot.geometry.camera import deck_to_camera
from patriot.geometry.deck_pose import F_SCALE_PX
from patriot.geometry.deck_pose_batch import DeckPoseProblem, negative_log_likelihood, solve_deck_poses
from patriot.geometry.pose import PoseSolution, observe_keypoints


def reference_negative_log_likelihood(problem: DeckPoseProblem, x: float, y: float, yaw: float) -> float:
    """−Σ log p over every used keypoint's x and y pixel error, p the Cauchy density of scale
    F_SCALE_PX / √confidence, the model placed by hand and projected by ``cv2.projectPoints``,
    less the density's normalisation (log π·scale), which depends on the keypoints only."""
    c, s = math.cos(yaw), math.sin(yaw)
    model = problem.model_points
    placed = np.column_stack(
        [c * model[:, 0] - s * model[:, 1] + x, s * model[:, 0] + c * model[:, 1] + y, model[:, 2]]
    )
    total = 0.0
    for observation in problem.observations:
        camera = observation.camera
        rvec, _ = cv2.Rodrigues(camera.R)
        pixels, _ = cv2.projectPoints(placed, rvec, camera.t, camera.K, camera.dist)
        used = (observation.weights > 0) & np.all(np.isfinite(observation.pixels), axis=1)
        errors = pixels.reshape(-1, 2)[used] - observation.pixels[used]
        scale = F_SCALE_PX / np.sqrt(observation.weights[used])[:, None]
        total += float(np.sum(-cauchy.logpdf(errors, scale=scale) - np.log(math.pi * scale)))
    return total


@pytest.fixture
def problem(rig, rng):
    """A spread F/A-18's keypoints (1 px noise, confidences 0.3–1) in every camera that sees 8."""
    model = load_aircraft("fa18").points("spread")
    views = observe_keypoints(
        rig, model, 120.0, 8.0, math.radians(40.0), noise_px=1.0, rng=rng, min_visible=8
    )
    assert len(views) >= 2
    for view in views:
        view.weights = np.where(view.weights > 0, rng.uniform(0.3, 1.0, len(view.weights)), 0.0)
    return DeckPoseProblem(views, model)


def test_the_likelihood_is_the_cauchy_density_of_the_solvers_scale_at_the_solved_pose(problem):
    """At the solved pose and at a pose 0.5 m, 2° away: the same number as the reference, to 1e-6
    relative (both sum the same ~100 logs in float64; OpenCV's and NumPy's projections agree to
    far below a pixel's millionth), and the solved pose is the likelier one."""
    (solution,) = solve_deck_poses([problem])
    assert solution.success
    solved = negative_log_likelihood(problem, solution)
    expected = reference_negative_log_likelihood(problem, solution.x, solution.y, solution.yaw)
    assert solved == pytest.approx(expected, rel=1e-6)
    moved = PoseSolution(
        **{**solution.__dict__, "x": solution.x + 0.5, "yaw": solution.yaw + math.radians(2)}
    )
    worse = negative_log_likelihood(problem, moved)
    assert worse == pytest.approx(
        reference_negative_log_likelihood(problem, moved.x, moved.y, moved.yaw), rel=1e-6
    )
    assert worse > solved


def test_a_failed_solution_or_a_keypoint_behind_its_camera_explains_nothing(problem):
    failed = PoseSolution.failed("deck", problem.observations, "no seed")
    assert negative_log_likelihood(problem, failed) == math.inf
    (solution,) = solve_deck_poses([problem])
    camera = problem.observations[0].camera
    behind = 2.0 * camera.center[:2] - np.array([solution.x, solution.y])  # mirrored through the camera
    far = PoseSolution(**{**solution.__dict__, "x": float(behind[0]), "y": float(behind[1])})
    assert deck_to_camera(camera, np.array([[*behind, 0.0]]))[0, 2] < 0  # the premise: behind it
    assert negative_log_likelihood(problem, far) == math.inf
    with pytest.raises(ValueError, match="loss"):
        negative_log_likelihood(problem, solution, loss="tukey")
