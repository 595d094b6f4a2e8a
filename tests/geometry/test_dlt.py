"""The normalized DLT, its decomposition (against OpenCV) and its RANSAC."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from patriot.geometry.calibration_points import sample_calibration_points
from patriot.geometry.camera import Camera, look_at_rotation, project_points
from patriot.geometry.dlt import (
    decompose_projection_matrix,
    dlt_projection_matrix,
    is_coplanar,
    normalizing_transform,
    ransac_dlt,
)


def projection_matrix(camera: Camera) -> np.ndarray:
    return camera.K @ np.column_stack([camera.R, camera.t])


def unit_frobenius(P: np.ndarray) -> np.ndarray:
    P = P / np.linalg.norm(P)
    return P if P[2, 3] >= 0 else -P


@pytest.mark.parametrize("index", [0, 2, 5])
def test_dlt_recovers_the_projection_matrix_up_to_scale(rig, rng, index):
    camera = rig[index]
    points, pixels = sample_calibration_points(camera, rng, 30)
    P = dlt_projection_matrix(points, pixels)
    np.testing.assert_allclose(unit_frobenius(P), unit_frobenius(projection_matrix(camera)), atol=1e-10)


def test_normalization_centres_and_scales(rng):
    points = rng.normal([150.0, 5.0, 3.0], [80.0, 20.0, 5.0], size=(40, 3))
    T = normalizing_transform(points)
    normalized = (np.column_stack([points, np.ones(40)]) @ T.T)[:, :3]
    np.testing.assert_allclose(normalized.mean(axis=0), 0.0, atol=1e-12)
    assert np.linalg.norm(normalized, axis=1).mean() == pytest.approx(np.sqrt(3))


def test_decomposition_matches_opencv(rng):
    position = np.array([192.0, -27.0, 31.0])
    R = look_at_rotation(position, np.array([120.0, 20.0, 0.0]))
    K = np.array([[2100.0, 1.5, 940.0], [0.0, 2080.0, 560.0], [0.0, 0.0, 1.0]])
    P = -3.7 * K @ np.column_stack([R, -R @ position])  # any scale and sign
    K_ours, R_ours, t_ours = decompose_projection_matrix(P)
    K_cv, R_cv, C_cv = cv2.decomposeProjectionMatrix(P)[:3]
    # OpenCV's RQ leaves signs free: make K's diagonal positive (flipping R's rows to match), then
    # take P's overall sign out of R.
    signs = np.diag(np.sign(np.diag(K_cv)))
    K_cv, R_cv = K_cv @ signs / abs(K_cv[2, 2]), signs @ R_cv
    if np.linalg.det(R_cv) < 0:
        R_cv = -R_cv
    np.testing.assert_allclose(K_ours, K_cv, rtol=1e-9)
    np.testing.assert_allclose(R_ours, R_cv, atol=1e-9)
    np.testing.assert_allclose(-R_ours.T @ t_ours, C_cv[:3, 0] / C_cv[3, 0], atol=1e-7)
    assert np.linalg.det(R_ours) == pytest.approx(1.0)


def test_singular_projection_matrix_is_refused():
    with pytest.raises(ValueError, match="singular"):
        decompose_projection_matrix(np.zeros((3, 4)))


def test_coplanarity(rig, rng):
    points, _ = sample_calibration_points(rig[2], rng, 30)
    assert not is_coplanar(points)
    assert is_coplanar(points[points[:, 2] == 0.0])
    tilted = points.copy()
    tilted[:, 2] = 0.1 * tilted[:, 0] - 0.2 * tilted[:, 1] + 4.0  # a plane, not the deck's
    assert is_coplanar(tilted)


def test_ransac_finds_the_mislabeled_points(rig, rng):
    camera = rig[2]
    points, pixels = sample_calibration_points(camera, rng, 30)
    pixels = pixels + rng.normal(0.0, 1.0, pixels.shape)
    bad = np.array([3, 11, 19, 27])
    pixels[bad] += rng.choice([-1.0, 1.0], size=(4, 2)) * 60.0
    inliers = ransac_dlt(points, pixels, 5.0, np.random.default_rng(0))
    np.testing.assert_array_equal(np.flatnonzero(~inliers), bad)
    projected, _ = project_points(camera, points)
    assert np.all(np.linalg.norm(projected[inliers] - pixels[inliers], axis=1) < 5.0)
