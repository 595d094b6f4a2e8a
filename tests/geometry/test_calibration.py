"""Calibration from deck points: exact recovery, OpenCV's calibrateCamera as the noisy reference,
RANSAC against mislabeled points, known intrinsics (solvePnP), and the errors for degenerate input."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from patriot.errors import PatriotError
from patriot.geometry.calibration import calibrate_camera, distortion_terms_for
from patriot.geometry.calibration_points import sample_calibration_points
from patriot.geometry.camera import Camera, project_points

RIG_CAMERAS = ["pano_1", "pano_2", "pano_3", "pano_4", "pano_5", "fixed_fwd", "fixed_aft"]


def by_name(rig, name: str) -> Camera:
    return next(c for c in rig if c.name == name)


def distorted(camera: Camera, dist) -> Camera:
    """The rig camera with a non-square, off-centre K and distortion ``dist`` as for the panoramic
    lens (scaled for a wider lens so that it moves the image corners as much)."""
    f = camera.K[0, 0]
    K = np.array([[1.02 * f, 0.0, 941.0], [0.0, 0.99 * f, 556.0], [0.0, 0.0, 1.0]])
    s = (f / 2156.2) ** 2
    return replace(camera, K=K, dist=np.asarray(dist, dtype=float) * [s, s**2, 1.0, 1.0, s**3])


def relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def assert_same_camera(estimate: Camera, truth: Camera, tolerance: float = 1e-6) -> None:
    assert relative(estimate.K, truth.K) < tolerance
    assert np.linalg.norm(estimate.R - truth.R) < tolerance
    assert relative(estimate.t, truth.t) < tolerance
    assert np.abs(estimate.dist - truth.dist).max() < tolerance


def mislabel(pixels: np.ndarray, rows: np.ndarray, rng, camera: Camera) -> np.ndarray:
    """Move ``rows`` by 50-100 px in random directions, staying inside the image."""
    pixels = pixels.copy()
    size = np.array([camera.width - 1.0, camera.height - 1.0])
    for row in rows:
        angle, length = rng.uniform(0, 2 * np.pi), rng.uniform(50, 100)
        shift = length * np.array([np.cos(angle), np.sin(angle)])
        outside = (pixels[row] + shift < 0) | (pixels[row] + shift > size)
        pixels[row] += np.where(outside, -shift, shift)
    return pixels


@pytest.mark.parametrize("name", RIG_CAMERAS)
def test_noise_free_points_recover_each_rig_camera(rig, rng, name):
    camera = by_name(rig, name)
    points, pixels = sample_calibration_points(camera, rng, 30)
    result = calibrate_camera(points, pixels, name=name)
    assert_same_camera(result.camera, camera)
    assert result.rms_px < 1e-6 and len(result.rejected) == 0
    assert result.camera.name == name and (result.camera.width, result.camera.height) == (1920, 1080)


def test_noise_free_points_recover_a_distorted_camera_with_the_default_terms(rig, rng):
    camera = distorted(by_name(rig, "pano_3"), [-0.12, 0.05, 0.0, 0.0, 0.0])
    points, pixels = sample_calibration_points(camera, rng, 30)
    result = calibrate_camera(points, pixels)
    assert result.refined == ("fx", "fy", "cx", "cy", "k1", "k2", "rotation", "translation")
    assert_same_camera(result.camera, camera)
    assert result.rms_px < 1e-6


@pytest.mark.parametrize("name", ["pano_2", "fixed_aft"])
def test_noise_free_points_recover_all_five_distortion_terms_when_asked(rig, rng, name):
    camera = distorted(by_name(rig, name), [-0.12, 0.05, 0.001, -0.0008, -0.01])
    points, pixels = sample_calibration_points(camera, rng, 30)
    result = calibrate_camera(points, pixels, distortion_terms=5)
    assert_same_camera(result.camera, camera)
    assert result.rms_px < 1e-6


@pytest.mark.parametrize(
    ("name", "terms", "opencv_flags"),
    [
        ("pano_3", 2, cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST),
        ("fixed_fwd", 2, cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST),
        ("pano_1", 0, cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST),
        ("pano_5", 4, cv2.CALIB_FIX_K3),
    ],
)
def test_noisy_reprojection_error_matches_opencv_calibrate_camera(rig, rng, name, terms, opencv_flags):
    camera = distorted(by_name(rig, name), [-0.05, 0.02, 0.0, 0.0, 0.0])
    points, pixels = sample_calibration_points(camera, rng, 30)
    pixels = pixels + rng.normal(0.0, 1.0, pixels.shape)
    ours = calibrate_camera(points, pixels, distortion_terms=terms)
    assert len(ours.rejected) == 0

    # Non-planar points: OpenCV needs an initial K; give it the true one (its best case).
    _, K, dist, rvecs, tvecs = cv2.calibrateCamera(
        [points.astype(np.float32)],
        [pixels.astype(np.float32)],
        (camera.width, camera.height),
        camera.K.copy(),
        np.zeros(5),
        flags=cv2.CALIB_USE_INTRINSIC_GUESS | opencv_flags,
    )
    reference, _ = cv2.projectPoints(points, rvecs[0], tvecs[0], K, dist)
    opencv_rms = np.sqrt(np.mean(np.sum((reference.reshape(-1, 2) - pixels) ** 2, axis=1)))
    assert 0.5 < opencv_rms < 2.0
    assert ours.rms_px == pytest.approx(opencv_rms, rel=0.05)
    # the same minimum: the same camera, well within the noise
    assert relative(ours.camera.K, K) < 1e-4


def test_ransac_rejects_mislabeled_points_and_still_recovers_the_camera(rig, rng):
    # 27 good points: the default rule fits k1 only
    camera = distorted(by_name(rig, "pano_4"), [-0.08, 0.0, 0.0, 0.0, 0.0])
    points, pixels = sample_calibration_points(camera, rng, 30)
    bad = np.sort(rng.choice(30, 3, replace=False))
    result = calibrate_camera(points, mislabel(pixels, bad, rng, camera))
    np.testing.assert_array_equal(result.rejected, bad)
    assert np.all(result.errors_px[bad] > 40.0)
    assert_same_camera(result.camera, camera)


@pytest.mark.parametrize("name", ["pano_1", "pano_3", "fixed_fwd", "fixed_aft"])
def test_ransac_with_noise_rejects_exactly_the_mislabeled_points(rig, rng, name):
    camera = distorted(by_name(rig, name), [-0.04, 0.01, 0.0, 0.0, 0.0])
    points, pixels = sample_calibration_points(camera, rng, 30)
    bad = np.sort(rng.choice(30, 3, replace=False))
    pixels = mislabel(pixels + rng.normal(0.0, 1.0, pixels.shape), bad, rng, camera)
    result = calibrate_camera(points, pixels)
    np.testing.assert_array_equal(result.rejected, bad)
    assert 0.5 < result.rms_px < 2.0
    check_points, check_pixels = sample_calibration_points(camera, rng, 200)
    projected, _ = project_points(result.camera, check_points)
    assert np.sqrt(np.mean(np.sum((projected - check_pixels) ** 2, axis=1))) < 3.0


def test_known_intrinsics_solve_coplanar_deck_points(rig, rng):
    camera = distorted(by_name(rig, "pano_2"), [-0.05, 0.01, 0.0005, 0.0002, 0.0])
    camera.K[0, 1] = 0.8  # a skew, which OpenCV's solvePnP alone would ignore
    points, pixels = sample_calibration_points(camera, rng, 12, elevated_fraction=0.0)
    assert np.all(points[:, 2] == 0.0)
    lab = replace(camera, name="lab", R=np.eye(3), t=np.zeros(3))
    result = calibrate_camera(points, pixels, intrinsics=lab, name="pano_2")
    assert result.refined == ("rotation", "translation")
    assert_same_camera(result.camera, camera, 1e-9)
    assert result.camera.name == "pano_2"


def test_known_intrinsics_reject_mislabeled_points(rig, rng):
    camera = by_name(rig, "fixed_fwd")
    points, pixels = sample_calibration_points(camera, rng, 15, elevated_fraction=0.0)
    pixels = mislabel(pixels, np.array([2, 9]), rng, camera)
    result = calibrate_camera(points, pixels, intrinsics=camera)
    np.testing.assert_array_equal(result.rejected, [2, 9])
    assert_same_camera(result.camera, camera)


def test_the_distortion_rule_is_the_documented_one():
    counts = [6, 9, 10, 29, 30, 99, 100, 1000]
    assert [distortion_terms_for(n) for n in counts] == [0, 0, 1, 1, 2, 2, 4, 4]


def degenerate_cases(rig, rng):
    camera = by_name(rig, "pano_3")
    points, pixels = sample_calibration_points(camera, rng, 30)
    deck, deck_pixels = points[points[:, 2] == 0.0], pixels[points[:, 2] == 0.0]
    order = np.argsort(points[:, 2])[: len(deck) + 1]  # the deck points and one above
    line = points[0] + np.outer(np.linspace(0.0, 1.0, 10), points[1] - points[0])  # in view
    nan_pixels = pixels.copy()
    nan_pixels[2, 1] = np.nan
    outside = pixels.copy()
    outside[4] = [2500.0, 10.0]
    mirrored = points * [1.0, -1.0, 1.0]
    return {
        "five points": ((points[:5], pixels[:5]), {}, "at least 6 points"),
        "coplanar": ((deck, deck_pixels), {}, "coplanar.*known intrinsics"),
        "one off the plane": ((points[order], pixels[order]), {}, "all coplanar but one"),
        "collinear": ((line, project_points(camera, line)[0]), {}, "collinear"),
        "nan": ((points, nan_pixels), {}, "point 3: not a finite number"),
        "outside": ((points, outside), {}, r"point 5: pixel \(2500, 10\) is outside the 1920x1080 image"),
        "mirrored": ((mirrored, pixels), {}, "mirrored"),
        "labels": ((points, nan_pixels), {"labels": [f"pts.csv: line {i + 2}" for i in range(30)]}, "line 4"),
        "terms": ((points, pixels), {"distortion_terms": 3}, "distortion terms"),
        "too many terms": ((points[:7], pixels[:7]), {"distortion_terms": 5}, "cannot fix 15"),
        "threshold": ((points, pixels), {"ransac_threshold_px": 0.0}, "threshold"),
        "terms with intrinsics": (
            (deck, deck_pixels),
            {"intrinsics": camera, "distortion_terms": 2},
            "intrinsics",
        ),
        "three with intrinsics": ((deck[:3], deck_pixels[:3]), {"intrinsics": camera}, "at least 4 points"),
        "collinear with intrinsics": (
            (line, project_points(camera, line)[0]),
            {"intrinsics": camera},
            "collinear",
        ),
    }


@pytest.mark.parametrize(
    "case",
    [
        "five points",
        "coplanar",
        "one off the plane",
        "collinear",
        "nan",
        "outside",
        "mirrored",
        "labels",
        "terms",
        "too many terms",
        "threshold",
        "terms with intrinsics",
        "three with intrinsics",
        "collinear with intrinsics",
    ],
)
def test_degenerate_input_is_a_one_line_error(rig, rng, case):
    (points, pixels), options, message = degenerate_cases(rig, rng)[case]
    with pytest.raises(PatriotError, match=message) as info:
        calibrate_camera(points, pixels, **options)
    assert "\n" not in str(info.value)


def test_mostly_wrong_points_are_an_error_not_a_camera(rig, rng):
    camera = by_name(rig, "pano_3")
    points, pixels = sample_calibration_points(camera, rng, 20)
    shuffled = pixels[rng.permutation(20)]
    with pytest.raises(PatriotError, match="agree on one"):
        calibrate_camera(points, shuffled)
