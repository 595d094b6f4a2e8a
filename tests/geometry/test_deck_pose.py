"""The deck-constrained (x, y, yaw) solver: round trips through the island rig's cameras.

Random poses on the deck are projected with ``project_points`` (itself tested against OpenCV) into
the cameras that see them; the solver must recover them exactly without noise, stay within spec with
1 px noise and 3 wildly wrong keypoints, and give a covariance that matches its actual errors.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from patriot.geometry.camera import Camera, look_at_rotation, project_points
from patriot.geometry.deck_pose import residuals_and_jacobian, rigid_motions_from_pairs, solve_deck_pose
from patriot.geometry.pose import (
    KeypointObservation,
    ObservationRows,
    observe_keypoints,
    planar_pose_to_deck,
    planar_poses_to_deck,
    project_rows,
)
from patriot.records import Keypoints


def random_pose(rng) -> tuple[float, float, float]:
    return float(rng.uniform(40, 300)), float(rng.uniform(-25, 35)), float(rng.uniform(-math.pi, math.pi))


def views(rig, model, pose, rng, noise_px=0.0, min_visible=4):
    return observe_keypoints(rig, model, *pose, noise_px=noise_px, rng=rng, min_visible=min_visible)


def random_view(rig, model, rng, noise_px=0.0):
    """A random pose and the one camera's observation in which all its keypoints are in the image."""
    while True:
        pose = random_pose(rng)
        observations = views(rig, model, pose, rng, noise_px, min_visible=len(model))
        if observations:
            return pose, observations[0]


def best_view(observations):
    return max(observations, key=lambda o: int(o.used.sum()))


def errors(solution, pose) -> tuple[float, float]:
    """Planar distance (m) and |yaw error| (deg) of a solution."""
    x, y, yaw = pose
    return math.hypot(solution.x - x, solution.y - y), abs(
        math.degrees(math.remainder(solution.yaw - yaw, 2 * math.pi))
    )


def with_outliers(observation, rng, count=3):
    """A copy with ``count`` used keypoints moved 50–300 px in random directions; returns (copy, indices)."""
    pixels = observation.pixels.copy()
    bad = rng.choice(np.flatnonzero(observation.used), count, replace=False)
    angle = rng.uniform(0, 2 * math.pi, count)
    pixels[bad] += rng.uniform(50, 300, count)[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    return KeypointObservation(observation.camera, pixels, observation.weights.copy()), bad


def distorted(camera: Camera) -> Camera:
    """The camera with barrel distortion and a little skew, same pose."""
    K = camera.K.copy()
    K[0, 1] = 0.8
    return Camera(
        camera.name + "_dist",
        camera.width,
        camera.height,
        K,
        [-0.1, 0.04, 1e-3, -5e-4, -0.01],
        camera.R,
        camera.t,
    )


def test_row_projection_and_jacobian_match_opencv_and_finite_differences(rig, fa18, rng):
    camera = distorted(rig[2])
    camera_no_skew = Camera(
        "noskew",
        1920,
        1080,
        np.array([[1800.0, 0.0, 950.0], [0.0, 1790.0, 530.0], [0.0, 0.0, 1.0]]),
        camera.dist,
        camera.R,
        camera.t,
    )
    points = planar_pose_to_deck(fa18.points("spread"), 150.0, 5.0, 0.7)
    for cam in (camera, camera_no_skew):
        observation = KeypointObservation(cam, np.zeros((17, 2)), np.ones(17))
        rows = ObservationRows.stack([observation])
        pixels, depth, jacobian = project_rows(rows, points)
        reference, reference_depth = project_points(cam, points)
        np.testing.assert_allclose(pixels, reference, atol=1e-9)
        np.testing.assert_allclose(depth, reference_depth, atol=1e-9)
        step = 1e-5
        for axis in range(3):
            delta = np.zeros(3)
            delta[axis] = step
            numeric = (project_rows(rows, points + delta)[0] - project_rows(rows, points - delta)[0]) / (
                2 * step
            )
            np.testing.assert_allclose(jacobian[:, :, axis], numeric, atol=1e-5)
    opencv, _ = cv2.projectPoints(
        points, camera_no_skew.rvec, camera_no_skew.t, camera_no_skew.K, camera_no_skew.dist
    )
    rows = ObservationRows.stack([KeypointObservation(camera_no_skew, np.zeros((17, 2)), np.ones(17))])
    np.testing.assert_allclose(project_rows(rows, points)[0], opencv.reshape(-1, 2), atol=1e-6)


def test_pose_jacobian_matches_finite_differences(rig, fa18, rng):
    model = fa18.points("folded")
    pose = (200.0, 12.0, 2.5)
    observations = views(rig, model, pose, rng, noise_px=1.0)
    rows = ObservationRows.stack(observations)
    params = np.array([200.3, 11.8, 2.49])
    _, jacobian, _ = residuals_and_jacobian(rows, model, params)
    for axis, step in enumerate([1e-6, 1e-6, 1e-8]):
        delta = np.zeros(3)
        delta[axis] = step
        plus = residuals_and_jacobian(rows, model, params + delta)[0]
        minus = residuals_and_jacobian(rows, model, params - delta)[0]
        # central differences round like the pixels they subtract: 2000 px · 2.2e-16 / (2 · step)
        # ≈ 2e-5 px per unit for the yaw's 1e-8 step (2e-7 for the 1e-6 m steps); truncation is
        # O(step²), far below
        np.testing.assert_allclose(jacobian[:, axis], (plus - minus) / (2 * step), rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize("wings", ["spread", "folded"])
def test_exact_recovery_without_noise_single_and_multi_camera(rig, fa18, rng, wings):
    model = fa18.points(wings)
    for _ in range(15):
        pose = random_pose(rng)
        observations = views(rig, model, pose, rng)
        for subset in (observations, [best_view(observations)]):
            solution = solve_deck_pose(subset, model)
            assert solution.success, solution.reason
            distance, yaw_error = errors(solution, pose)
            assert distance <= 1e-6 and yaw_error <= 1e-6
            assert solution.rms_px < 1e-6
            assert all(np.array_equal(m, o.used) for m, o in zip(solution.inlier_mask, subset, strict=True))


def test_exact_recovery_through_a_distorted_skewed_camera(fa18, rig, rng):
    camera = distorted(rig[2])
    model = fa18.points("spread")
    for _ in range(5):
        pose, observation = random_view([camera], model, rng)
        solution = solve_deck_pose([observation], model)
        distance, yaw_error = errors(solution, pose)
        assert solution.success and distance <= 1e-6 and yaw_error <= 1e-6


def test_error_distribution_with_one_pixel_noise(rig, fa18, rng):
    model = fa18.points("spread")
    results = {"multi": [], "single": []}
    while len(results["multi"]) < 80:
        pose = random_pose(rng)
        observations = views(rig, model, pose, rng, noise_px=1.0)
        if not observations:  # e.g. right under the island cameras
            continue
        results["multi"].append(errors(solve_deck_pose(observations, model), pose))
        results["single"].append(errors(solve_deck_pose([best_view(observations)], model), pose))
    for name, values in results.items():
        distance, yaw_error = np.array(values).T
        print(
            f"deck solver, {name} camera, 1 px noise, 80 poses: distance median {np.median(distance):.3f} m "
            f"p95 {np.percentile(distance, 95):.3f} m; yaw median {np.median(yaw_error):.3f}° "
            f"p95 {np.percentile(yaw_error, 95):.3f}°"
        )
        assert np.median(distance) < 0.3 and np.median(yaw_error) < 0.5
    # several cameras see more keypoints: never worse in the median than the best one alone
    assert np.median(np.array(results["multi"])[:, 1]) <= np.median(np.array(results["single"])[:, 1])


@pytest.mark.parametrize("loss", ["cauchy", "huber"])
def test_three_wild_keypoints_are_rejected(rig, fa18, rng, loss):
    model = fa18.points("spread")
    panorama = [c for c in rig if c.name.startswith("pano")]  # the cameras the 1 m / 0.5° spec is built on
    for _ in range(25):
        pose, observation = random_view(panorama, model, rng, noise_px=1.0)
        corrupted, bad = with_outliers(observation, rng)
        solution = solve_deck_pose([corrupted], model, loss=loss)
        distance, yaw_error = errors(solution, pose)
        assert solution.success and distance <= 1.0 and yaw_error <= 0.5, (pose, distance, yaw_error)
        assert not solution.inlier_mask[0][bad].any()
        assert solution.inlier_mask[0].sum() >= 12


def test_zero_weight_rows_are_ignored(rig, fa18, rng):
    model = fa18.points("folded")
    pose = (180.0, 10.0, 1.0)
    observations = views(rig, model, pose, rng, noise_px=1.0)
    reference = solve_deck_pose(observations, model)
    garbage = []
    for o in observations:
        pixels, weights = o.pixels.copy(), o.weights.copy()
        drop = np.flatnonzero(o.used)[::4]
        weights[drop] = 0.0
        pixels[drop] = rng.uniform(-1e4, 1e4, (len(drop), 2))
        pixels[~o.used] = 12345.0  # no NaN needed: weight 0 is enough
        garbage.append(KeypointObservation(o.camera, pixels, weights))
    solution = solve_deck_pose(garbage, model)
    clean = [
        KeypointObservation(o.camera, np.where(g.weights[:, None] > 0, o.pixels, np.nan), g.weights)
        for o, g in zip(observations, garbage, strict=True)
    ]
    expected = solve_deck_pose(clean, model)
    assert solution.success and reference.success
    np.testing.assert_allclose(
        [solution.x, solution.y, solution.yaw], [expected.x, expected.y, expected.yaw], atol=1e-9
    )
    for mask, g in zip(solution.inlier_mask, garbage, strict=True):
        assert not mask[g.weights == 0].any()
    assert len(solution.residuals_px) == sum(int((g.weights > 0).sum()) for g in garbage)


def test_weights_shift_the_fit_toward_confident_keypoints(rig, fa18, rng):
    """A keypoint 6 px off pulls the fit less when its weight is low."""
    model = fa18.points("spread")
    pose = (160.0, 0.0, 0.4)
    observation = best_view(views(rig, model, pose, rng, min_visible=17))
    pixels = observation.pixels.copy()
    pixels[0] += [3.0, 3.0]
    shifts = []
    for weight in (1.0, 0.1):
        weights = np.ones(17)
        weights[0] = weight
        solution = solve_deck_pose(
            [KeypointObservation(observation.camera, pixels, weights)], model, loss="linear"
        )
        shifts.append(errors(solution, pose)[0])
    assert shifts[1] < 0.5 * shifts[0]


def test_covariance_is_positive_definite_and_calibrated(rig, fa18, rng):
    model = fa18.points("spread")
    squared_mahalanobis, sigma_ratio = [], []
    for _ in range(60):
        pose, clean = random_view(rig, model, rng)
        noise = rng.normal(0.0, 1.0, clean.pixels.shape)
        solutions = [
            solve_deck_pose(
                [KeypointObservation(clean.camera, clean.pixels + s * noise, clean.weights)], model
            )
            for s in (0.5, 1.0)
        ]
        for solution in solutions:
            assert solution.success
            assert np.all(np.linalg.eigvalsh(solution.covariance) > 0)
        sigma_ratio.append(math.sqrt(solutions[1].covariance[2, 2] / solutions[0].covariance[2, 2]))
        solution = solutions[1]
        error = np.array(
            [solution.x - pose[0], solution.y - pose[1], math.remainder(solution.yaw - pose[2], 2 * math.pi)]
        )
        squared_mahalanobis.append(error @ np.linalg.solve(solution.covariance, error))
    # Doubling the pixel noise doubles the yaw σ; the normalized errors follow χ²(3) (mean 3).
    assert np.median(sigma_ratio) == pytest.approx(2.0, rel=0.05)
    print(f"deck solver: mean squared Mahalanobis error {np.mean(squared_mahalanobis):.2f} (χ²(3) mean 3)")
    assert 2.0 < np.mean(squared_mahalanobis) < 4.5


def test_init_gives_the_same_optimum(rig, fa18, rng):
    model = fa18.points("spread")
    pose = (90.0, 20.0, -1.2)
    observations = views(rig, model, pose, rng, noise_px=1.0)
    seeded = solve_deck_pose(observations, model)
    started = solve_deck_pose(observations, model, init=(pose[0] + 1.5, pose[1] - 1.0, pose[2] + 0.05))
    np.testing.assert_allclose(
        [seeded.x, seeded.y, seeded.yaw], [started.x, started.y, started.yaw], atol=1e-6
    )


def test_failures_return_success_false(rig, fa18, rng):
    model = fa18.points("spread")
    observation = best_view(views(rig, model, (150.0, 0.0, 0.0), rng, min_visible=17))
    weights = np.zeros(17)
    weights[[0, 4, 5]] = 1.0
    three = solve_deck_pose([KeypointObservation(observation.camera, observation.pixels, weights)], model)
    assert not three.success and "3 keypoints" in three.reason and math.isnan(three.x)
    assert len(three.inlier_mask) == 1 and not three.inlier_mask[0].any()
    position = np.array([192.0, -27.0, 31.0])
    R = look_at_rotation(position, position + np.array([-50.0, 0.0, 40.0]))  # looking at the sky
    sky_camera = Camera("sky", 1920, 1080, rig[2].K, np.zeros(5), R, -R @ position)
    above = solve_deck_pose([KeypointObservation(sky_camera, observation.pixels, np.ones(17))], model)
    assert not above.success and "miss the deck" in above.reason
    assert not solve_deck_pose([], model).success


def test_observation_from_keypoints_record(rig, fa18):
    keypoints = Keypoints(rig[1].name, "fa18", np.full((17, 2), 100.0), np.linspace(0, 1, 17))
    observation = KeypointObservation.from_keypoints(keypoints, rig[1])
    assert observation.used.sum() == 16 and observation.weights[-1] == 1.0
    with pytest.raises(ValueError):
        KeypointObservation.from_keypoints(keypoints, rig[0])


def test_bad_shapes_raise_value_error(rig, fa18):
    with pytest.raises(ValueError):
        KeypointObservation(rig[0], np.zeros((17, 3)), np.ones(17))
    with pytest.raises(ValueError):
        KeypointObservation(rig[0], np.zeros((17, 2)), np.ones(16))
    with pytest.raises(ValueError):
        KeypointObservation(rig[0], np.zeros((17, 2)), -np.ones(17))
    with pytest.raises(ValueError):
        solve_deck_pose([KeypointObservation(rig[0], np.zeros((16, 2)), np.ones(16))], fa18.points("spread"))


def test_a_rigid_motion_from_a_pair_and_the_model_under_many_poses():
    """rigid_motions_from_pairs recovers the (x, y, yaw) that moved two model points, and
    planar_poses_to_deck applies many poses as planar_pose_to_deck applies one (R_z by hand)."""
    rng = np.random.default_rng(3)
    model = rng.uniform(-8.0, 8.0, (17, 3))
    poses = np.column_stack([rng.uniform(0, 300, 6), rng.uniform(-40, 40, 6), rng.uniform(-3, 3, 6)])
    moved = planar_poses_to_deck(model, poses)
    for pose, points in zip(poses, moved, strict=True):
        c, s = np.cos(pose[2]), np.sin(pose[2])
        by_hand = model @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T + [pose[0], pose[1], 0.0]
        np.testing.assert_allclose(points, by_hand, atol=1e-12)
    recovered = rigid_motions_from_pairs(
        np.repeat(model[None, 2, :2], 6, 0),
        np.repeat(model[None, 9, :2], 6, 0),
        moved[:, 2, :2],
        moved[:, 9, :2],
    )
    np.testing.assert_allclose(recovered[:, :2], poses[:, :2], atol=1e-9)
    np.testing.assert_allclose(
        np.remainder(recovered[:, 2] - poses[:, 2] + np.pi, 2 * np.pi) - np.pi, 0.0, atol=1e-12
    )
