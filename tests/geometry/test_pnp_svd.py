"""The paper's PnP + SVD solver: against OpenCV's solvePnP and SciPy's Kabsch, and round trips.

Random poses on the deck are projected into the island rig's cameras with ``project_points``; the
solver must recover them exactly without noise (single camera and fused), reject wild keypoints,
ignore zero-weight rows and give a covariance that scales with the pixel noise.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from patriot.geometry.camera import project_points
from patriot.geometry.pnp_svd import solve_pnp_svd, solve_pnp_svd_multi
from patriot.geometry.pose import KeypointObservation, align_rigid, observe_keypoints

from .test_deck_pose import distorted, errors, random_pose, random_view, with_outliers


def test_align_rigid_matches_scipy_kabsch(rng):
    source = rng.normal(0, 5, (17, 3))
    weights = rng.uniform(0.2, 1.0, 17)
    rotation = Rotation.random(random_state=7)
    target = rotation.apply(source) + np.array([100.0, -20.0, 3.0]) + rng.normal(0, 0.05, (17, 3))
    R, t = align_rigid(source, target, weights)
    mean_source, mean_target = np.average(source, 0, weights), np.average(target, 0, weights)
    reference, _ = Rotation.align_vectors(target - mean_target, source - mean_source, weights=weights)
    np.testing.assert_allclose(R, reference.as_matrix(), atol=1e-10)
    np.testing.assert_allclose(t, mean_target - R @ mean_source, atol=1e-10)
    # noise-free: exact; a mirrored target still gives a proper rotation (det +1)
    R, t = align_rigid(source, rotation.apply(source) + 4.0)
    np.testing.assert_allclose(R, rotation.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(t, 4.0, atol=1e-12)
    R2, _ = align_rigid(source[:, :2], source[:, :2] * [1.0, -1.0])
    assert np.linalg.det(R2) == pytest.approx(1.0)


def test_pnp_step_matches_opencv_solvepnp(rig, fa18, rng):
    model = fa18.points("spread")
    for _ in range(10):
        _, observation = random_view(rig, model, rng)
        solution = solve_pnp_svd(observation, model)
        camera = observation.camera
        found, rvec, tvec = cv2.solvePnP(
            model, observation.pixels, camera.K, camera.dist, flags=cv2.SOLVEPNP_ITERATIVE
        )
        assert found and solution.success
        np.testing.assert_allclose(solution.rigid_pose.rvec, rvec.reshape(3), atol=1e-7)
        np.testing.assert_allclose(solution.rigid_pose.tvec, tvec.reshape(3), atol=1e-6)
        # the SVD step composes to the same deck pose as R_cam⁻¹ ∘ (rvec, tvec)
        R_deck_model = camera.R.T @ cv2.Rodrigues(rvec)[0]
        np.testing.assert_allclose(solution.rigid_pose.R_deck_model, R_deck_model, atol=1e-7)


@pytest.mark.parametrize("wings", ["spread", "folded"])
def test_exact_recovery_without_noise_single_and_multi_camera(rig, fa18, rng, wings):
    model = fa18.points(wings)
    for _ in range(15):
        pose, observation = random_view(rig, model, rng)
        single = solve_pnp_svd(observation, model)
        assert single.success, single.reason
        distance, yaw_error = errors(single, pose)
        assert distance <= 1e-6 and yaw_error <= 1e-6
        assert abs(single.rigid_pose.height_m) < 1e-6
        assert abs(single.rigid_pose.roll_deg) < 1e-6 and abs(single.rigid_pose.pitch_deg) < 1e-6
        observations = observe_keypoints(rig, model, *pose, min_visible=6)
        multi = solve_pnp_svd_multi(observations, model)
        distance, yaw_error = errors(multi, pose)
        assert multi.success and distance <= 1e-6 and yaw_error <= 1e-6
        assert [c.solution.success for c in multi.cameras] == [True] * len(observations)


def test_exact_recovery_through_a_distorted_skewed_camera(rig, fa18, rng):
    """OpenCV ignores skew: the solver must go through normalized coordinates and still be exact."""
    camera = distorted(rig[2])
    model = fa18.points("folded")
    for _ in range(5):
        pose, observation = random_view([camera], model, rng)
        solution = solve_pnp_svd(observation, model)
        distance, yaw_error = errors(solution, pose)
        assert solution.success and distance <= 1e-6 and yaw_error <= 1e-6
        assert solution.rms_px < 1e-6


def test_error_distribution_with_one_pixel_noise(rig, fa18, rng):
    model = fa18.points("spread")
    results = {"single": [], "fused": []}
    for _ in range(100):
        pose, observation = random_view(rig, model, rng, noise_px=1.0)
        results["single"].append(errors(solve_pnp_svd(observation, model), pose))
        observations = observe_keypoints(rig, model, *pose, noise_px=1.0, rng=rng, min_visible=6)
        results["fused"].append(errors(solve_pnp_svd_multi(observations, model), pose))
    for name, values in results.items():
        distance, yaw_error = np.array(values).T
        print(
            f"pnp-svd, {name}, 1 px noise, 100 poses: distance median {np.median(distance):.3f} m "
            f"p95 {np.percentile(distance, 95):.3f} m; yaw median {np.median(yaw_error):.3f}° "
            f"p95 {np.percentile(yaw_error, 95):.3f}°"
        )
        assert np.median(distance) < 0.3 and np.median(yaw_error) < 0.5
    assert np.median(np.array(results["fused"])[:, 0]) < np.median(np.array(results["single"])[:, 0])


def test_three_wild_keypoints_are_rejected(rig, fa18, rng):
    model = fa18.points("spread")
    for noise_px in (0.0, 1.0):
        for _ in range(20):
            pose, observation = random_view(rig, model, rng, noise_px=noise_px)
            corrupted, bad = with_outliers(observation, rng)
            solution = solve_pnp_svd(corrupted, model)
            assert solution.success
            assert not solution.inlier_mask[0][bad].any()
            without = observation.weights.copy()
            without[bad] = 0.0
            reference = solve_pnp_svd(
                KeypointObservation(observation.camera, observation.pixels, without), model
            )
            # the outliers change nothing: same answer as with those keypoints removed
            np.testing.assert_allclose(
                [solution.x, solution.y, solution.yaw], [reference.x, reference.y, reference.yaw], atol=1e-6
            )
            if noise_px == 0.0:
                distance, yaw_error = errors(solution, pose)
                assert distance <= 1.0 and yaw_error <= 0.5


def test_zero_weight_rows_are_ignored(rig, fa18, rng):
    model = fa18.points("spread")
    _, observation = random_view(rig, model, rng, noise_px=1.0)
    weights = observation.weights.copy()
    weights[[1, 6, 11]] = 0.0
    garbage = observation.pixels.copy()
    garbage[[1, 6, 11]] = rng.uniform(-5e3, 5e3, (3, 2))
    nan = observation.pixels.copy()
    nan[[1, 6, 11]] = np.nan
    a = solve_pnp_svd(KeypointObservation(observation.camera, garbage, weights), model)
    b = solve_pnp_svd(KeypointObservation(observation.camera, nan, observation.weights), model)
    assert a.success and b.success
    np.testing.assert_allclose([a.x, a.y, a.yaw], [b.x, b.y, b.yaw], atol=1e-12)
    assert len(a.residuals_px) == 14 and not a.inlier_mask[0][[1, 6, 11]].any()


def test_covariance_is_positive_definite_and_scales_with_noise(rig, fa18, rng):
    model = fa18.points("spread")
    ratios, squared_mahalanobis = [], []
    for _ in range(40):
        pose, clean = random_view(rig, model, rng)
        noise = rng.normal(0.0, 1.0, clean.pixels.shape)
        solutions = [
            solve_pnp_svd(KeypointObservation(clean.camera, clean.pixels + s * noise, clean.weights), model)
            for s in (0.5, 1.0)
        ]
        for solution in solutions:
            assert solution.success and np.all(np.linalg.eigvalsh(solution.covariance) > 0)
            assert np.all(np.linalg.eigvalsh(solution.rigid_pose.covariance_6dof) > 0)
        ratios.append(math.sqrt(solutions[1].covariance[2, 2] / solutions[0].covariance[2, 2]))
        s = solutions[1]
        error = np.array([s.x - pose[0], s.y - pose[1], math.remainder(s.yaw - pose[2], 2 * math.pi)])
        squared_mahalanobis.append(error @ np.linalg.solve(s.covariance, error))
    assert np.median(ratios) == pytest.approx(2.0, rel=0.05)
    print(f"pnp-svd: mean squared Mahalanobis error {np.mean(squared_mahalanobis):.2f} (χ²(3) mean 3)")
    assert 1.5 < np.mean(squared_mahalanobis) < 5.0


def test_covariance_matches_a_finite_difference_jacobian(rig, fa18, rng):
    """σ²(JᵀJ)⁻¹ with J by central differences of project_points over (t, δ), R = exp([δ]×)·R₀."""
    model = fa18.points("spread")
    _, observation = random_view(rig, model, rng, noise_px=1.0)
    solution = solve_pnp_svd(observation, model)
    R0, t0 = np.array(solution.rigid_pose.R_deck_model), np.array(solution.rigid_pose.t_deck_model)

    def residuals(params):
        R = Rotation.from_rotvec(params[3:]).as_matrix() @ R0
        return (
            project_points(observation.camera, model @ R.T + t0 + params[:3])[0] - observation.pixels
        ).ravel()

    step = 1e-6
    jacobian = np.column_stack([(residuals(step * e) - residuals(-step * e)) / (2 * step) for e in np.eye(6)])
    r = residuals(np.zeros(6))
    expected = (r @ r) / (len(r) - 6) * np.linalg.inv(jacobian.T @ jacobian)
    np.testing.assert_allclose(solution.rigid_pose.covariance_6dof, expected, rtol=1e-4, atol=1e-14)


def test_fusion_is_tighter_than_each_camera_and_handles_the_yaw_wrap(rig, fa18, rng):
    model = fa18.points("spread")
    checked = 0
    while checked < 10:
        x, y, _ = random_pose(rng)
        pose = (x, y, math.pi - 1e-4)  # cameras' yaws straddle ±180°
        observations = observe_keypoints(rig, model, *pose, noise_px=1.0, rng=rng, min_visible=8)
        if len(observations) < 2:
            continue
        checked += 1
        fused = solve_pnp_svd_multi(observations, model)
        singles = [solve_pnp_svd(o, model) for o in observations]
        assert fused.success
        assert errors(fused, pose)[1] < 1.0
        for single in singles:
            assert np.all(np.linalg.eigvalsh(single.covariance - fused.covariance) > -1e-12)
        assert len(fused.inlier_mask) == len(observations)


def test_failures_return_success_false(rig, fa18, rng):
    model = fa18.points("spread")
    pose, observation = random_view(rig, model, rng)
    for keep in (3, 5):
        weights = np.zeros(17)
        weights[rng.choice(17, keep, replace=False)] = 1.0
        solution = solve_pnp_svd(KeypointObservation(observation.camera, observation.pixels, weights), model)
        assert not solution.success and math.isnan(solution.x) and "keypoints used" in solution.reason
    # one camera with too few keypoints: the others still give a fused pose; its rows are NaN
    few = KeypointObservation(observation.camera, observation.pixels, np.r_[np.ones(3), np.zeros(14)])
    fused = solve_pnp_svd_multi([observation, few], model)
    assert fused.success and errors(fused, pose)[0] < 1e-6
    assert [c.solution.success for c in fused.cameras] == [True, False]
    assert [c.camera for c in fused.cameras] == [observation.camera.name] * 2
    assert "keypoints used" in fused.cameras[1].solution.reason
    assert np.isnan(fused.residuals_px[-3:]).all() and not fused.inlier_mask[1].any()
    assert not solve_pnp_svd_multi([few], model).success
    with pytest.raises(ValueError):
        solve_pnp_svd(observation, model[:16])


def test_pose_solution_converts_to_a_deck_pose(rig, fa18, rng):
    model = fa18.points("spread")
    pose, observation = random_view(rig, model, rng)
    deck_pose = solve_pnp_svd(observation, model).to_deck_pose("AC101", "fa18")
    assert deck_pose.to_json()["yaw_deg"] == pytest.approx(math.degrees(pose[2]), abs=1e-3)
    assert deck_pose.covariance.shape == (3, 3)
    assert (deck_pose.x, deck_pose.y) == pytest.approx(pose[:2], abs=1e-6)
