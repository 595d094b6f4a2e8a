"""The batched deck-pose solver against its reference, scipy's :func:`solve_deck_pose`, problem by problem.

Random problems (island rig, the F/A-18, E-2 and MH-60 models, pixel noise, a few wild keypoints,
missing keypoints, one or several cameras, with and without ``init``) are solved in one batch and one
by one with scipy; both must agree on success, failure reason, pose, inliers and covariance. A
problem's answer must not depend on the other problems in its batch.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from patriot.assets import load_aircraft
from patriot.geometry.camera import Camera, look_at_rotation
from patriot.geometry.deck_pose import solve_deck_pose
from patriot.geometry.deck_pose_batch import DeckPoseProblem, solve_deck_poses, solve_deck_poses_scipy
from patriot.geometry.pose import KeypointObservation, observe_keypoints


def random_problem(rig, rng, noise_px: float = 1.0) -> DeckPoseProblem:
    """One aircraft at a random deck pose, seen by every camera or the best one, maybe corrupted."""
    model = load_aircraft(str(rng.choice(["fa18", "e2", "mh60"]))).points(
        str(rng.choice(["spread", "folded"]))
    )
    while True:
        pose = (rng.uniform(40, 300), rng.uniform(-25, 35), rng.uniform(-math.pi, math.pi))
        observations = observe_keypoints(rig, model, *pose, noise_px=noise_px, rng=rng, min_visible=4)
        if observations:
            break
    if rng.random() < 0.5:
        observations = [max(observations, key=lambda o: int(o.used.sum()))]
    corrupted = []
    for observation in observations:
        pixels, weights = observation.pixels.copy(), observation.weights.copy()
        used = np.flatnonzero(observation.used)
        if len(used) > 10 and rng.random() < 0.5:  # missing keypoints
            gone = rng.choice(used, 2, replace=False)
            weights[gone], pixels[gone] = 0.0, np.nan
            used = np.setdiff1d(used, gone)
        if len(used) > 8 and rng.random() < 0.5:  # wild keypoints
            bad = rng.choice(used, int(rng.integers(1, 4)), replace=False)
            angle = rng.uniform(0, 2 * math.pi, len(bad))
            pixels[bad] += rng.uniform(40, 250, len(bad))[:, None] * np.column_stack(
                [np.cos(angle), np.sin(angle)]
            )
        weights[weights > 0] = rng.uniform(0.5, 1.0, int((weights > 0).sum()))
        corrupted.append(KeypointObservation(observation.camera, pixels, weights))
    init = None
    if rng.random() < 0.3:
        init = (pose[0] + rng.normal(0, 1.0), pose[1] + rng.normal(0, 1.0), pose[2] + rng.normal(0, 0.05))
    return DeckPoseProblem(corrupted, model, init)


def assert_same(batch, reference, covariance_rtol: float = 1e-3) -> None:
    """The batched solution equals scipy's: pose 1e-4 m / 1e-5 rad, inliers, covariance, fit statistics.

    Covariance: within ``covariance_rtol`` of sqrt(Σii·Σjj), plus 1e-12 for noise-free (~1e-30) ones.
    """
    assert batch.success == reference.success, (batch.reason, reference.reason)
    assert batch.reason == reference.reason
    assert (batch.deck_fit is None) == (reference.deck_fit is None)
    assert len(batch.inlier_mask) == len(reference.inlier_mask)
    for mine, theirs in zip(batch.inlier_mask, reference.inlier_mask, strict=True):
        np.testing.assert_array_equal(mine, theirs)
    if not reference.success:
        assert math.isnan(batch.x) and math.isnan(batch.yaw)
        return
    assert abs(batch.x - reference.x) <= 1e-4 and abs(batch.y - reference.y) <= 1e-4
    assert abs(math.remainder(batch.yaw - reference.yaw, 2 * math.pi)) <= 1e-5
    assert -math.pi < batch.yaw <= math.pi
    scale = np.sqrt(np.outer(np.diag(reference.covariance), np.diag(reference.covariance)))
    assert np.all(np.abs(batch.covariance - reference.covariance) <= covariance_rtol * scale + 1e-12)
    np.testing.assert_allclose(batch.residuals_px, reference.residuals_px, atol=1e-3)
    assert batch.rms_px == pytest.approx(reference.rms_px, rel=1e-3, abs=1e-6)
    assert batch.n_used == reference.n_used and batch.n_inliers == reference.n_inliers
    for key in ("sigma_px", "inlier_threshold_px"):
        mine, theirs = getattr(batch.deck_fit, key), getattr(reference.deck_fit, key)
        assert mine == pytest.approx(theirs, rel=1e-3, abs=1e-6)
    np.testing.assert_allclose(batch.deck_fit.seed, reference.deck_fit.seed, atol=1e-9)


def test_random_problems_match_scipy(rig, rng):
    problems = [random_problem(rig, rng, noise_px=float(rng.uniform(0.3, 1.5))) for _ in range(60)]
    batch = solve_deck_poses(problems)
    assert len(batch) == len(problems)
    for problem, solution in zip(problems, batch, strict=True):
        assert_same(solution, solve_deck_pose(problem.observations, problem.model_points, init=problem.init))
    assert sum(s.success for s in batch) >= 55
    assert any(s.n_inliers < s.n_used for s in batch)  # the outlier refit was exercised


@pytest.mark.parametrize("loss", ["linear", "huber", "soft_l1", "cauchy", "arctan"])
def test_every_loss_matches_scipy(rig, rng, loss):
    problems = [random_problem(rig, rng) for _ in range(12)]
    batch = solve_deck_poses(problems, loss=loss, f_scale_px=2.0)
    for solution, reference in zip(
        batch, solve_deck_poses_scipy(problems, loss=loss, f_scale_px=2.0), strict=True
    ):
        assert_same(solution, reference)


def test_exact_recovery_without_noise(rig, fa18, rng):
    model = fa18.points("folded")
    poses = [
        (float(rng.uniform(40, 300)), float(rng.uniform(-25, 35)), float(rng.uniform(-3, 3)))
        for _ in range(8)
    ]
    problems = [DeckPoseProblem(observe_keypoints(rig, model, *pose, min_visible=4), model) for pose in poses]
    problems = [p for p in problems if p.observations]
    for problem, solution, pose in zip(problems, solve_deck_poses(problems), poses, strict=False):
        assert solution.success and solution.rms_px < 1e-6
        assert math.hypot(solution.x - pose[0], solution.y - pose[1]) < 1e-6
        assert abs(math.remainder(solution.yaw - pose[2], 2 * math.pi)) < 1e-8
        assert all(
            np.array_equal(m, o.used) for m, o in zip(solution.inlier_mask, problem.observations, strict=True)
        )


def test_failures_match_scipy_inside_a_batch(rig, fa18, rng):
    model = fa18.points("spread")
    observation = max(
        observe_keypoints(rig, model, 150.0, 0.0, 0.3, min_visible=17), key=lambda o: o.used.sum()
    )
    three = np.zeros(17)
    three[[0, 4, 5]] = 1.0
    five = np.zeros(17)
    five[[0, 3, 4, 5, 9]] = 1.0
    wild = observation.pixels.copy()
    wild[9] += [200.0, -150.0]
    position = np.array([192.0, -27.0, 31.0])
    R = look_at_rotation(position, position + np.array([-50.0, 0.0, 40.0]))  # looking at the sky
    sky = Camera("sky", 1920, 1080, rig[2].K, np.zeros(5), R, -R @ position)
    problems = [
        random_problem(rig, rng),
        DeckPoseProblem([KeypointObservation(observation.camera, observation.pixels, three)], model),
        DeckPoseProblem([], model),
        DeckPoseProblem([KeypointObservation(sky, observation.pixels, np.ones(17))], model),
        random_problem(rig, rng),
        DeckPoseProblem([KeypointObservation(observation.camera, wild, five)], model),
        DeckPoseProblem([observation], model, init=(150.5, -0.4, 0.28)),
    ]
    batch = solve_deck_poses(problems, min_keypoints=5)
    for solution, reference in zip(batch, solve_deck_poses_scipy(problems, min_keypoints=5), strict=True):
        assert_same(solution, reference)
    reasons = [s.reason or "" for s in batch]
    assert "3 keypoints used, need 5" in reasons[1] and "0 keypoints used" in reasons[2]
    assert "miss the deck" in reasons[3] and "4 inlier keypoints, need 5" in reasons[5]
    assert batch[0].success and batch[4].success and batch[6].success


def test_no_cross_talk_between_problems(rig, rng):
    problems = [random_problem(rig, rng) for _ in range(25)]
    together = solve_deck_poses(problems)
    for problem, solution in zip(problems, together, strict=True):
        (alone,) = solve_deck_poses([problem])
        assert solution.success == alone.success and solution.reason == alone.reason
        if solution.success:
            # alone and in a batch the same rows are summed, but NumPy's vectorised loops may group
            # float64 sums differently with the arrays' length and alignment: ulps (~1e-14 m),
            # which the converged iterations do not grow; the covariance likewise, relative
            np.testing.assert_allclose(
                [solution.x, solution.y, solution.yaw], [alone.x, alone.y, alone.yaw], atol=1e-9
            )
            np.testing.assert_allclose(solution.covariance, alone.covariance, rtol=1e-6, atol=1e-15)
        for mine, theirs in zip(solution.inlier_mask, alone.inlier_mask, strict=True):
            np.testing.assert_array_equal(mine, theirs)


def test_bad_arguments_raise_value_error(rig, fa18):
    problem = DeckPoseProblem([KeypointObservation(rig[0], np.zeros((17, 2)), np.ones(17))], fa18.points())
    assert solve_deck_poses([]) == []
    with pytest.raises(ValueError, match="loss"):
        solve_deck_poses([problem], loss="tukey")
    with pytest.raises(ValueError, match="min_keypoints"):
        solve_deck_poses([problem], min_keypoints=1)
    with pytest.raises(ValueError):
        solve_deck_poses([DeckPoseProblem(problem.observations, fa18.points()[:16])])
