"""The information-weighted combination of an outline fit with its keypoint pose
(pipelines/outline_trust.py), against a weighted least-squares solve of the same two estimates."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from patriot.pipelines.outline import OutlineConfig, OutlineRefiner
from patriot.pipelines.outline_trust import CHI2_99_3DOF, fuse_outline_with_keypoints
from patriot.records import DeckPose, wrap_deg


def whitened_least_squares(means, covariances):
    """The (3,) pose minimising Σ (m − p)ᵀ C⁻¹ (m − p): each estimate's rows whitened by the
    Cholesky factor of its information and stacked, solved by numpy's lstsq."""
    rows, targets = [], []
    for mean, cov in zip(means, covariances, strict=True):
        factor = np.linalg.cholesky(np.linalg.inv(cov)).T
        rows.append(factor)
        targets.append(factor @ mean)
    solution, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(targets), rcond=None)
    return solution


def random_covariance(rng, sigmas):
    basis, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    scale = np.diag(sigmas)
    return scale @ basis @ np.diag(rng.uniform(0.5, 2.0, 3)) @ basis.T @ scale


def test_the_fused_pose_is_the_weighted_least_squares_of_the_two():
    rng = np.random.default_rng(3)
    for _ in range(20):
        kp_cov = random_covariance(rng, [0.2, 0.1, math.radians(0.4)])
        fit_cov = random_covariance(rng, [0.05, 0.03, math.radians(0.3)])
        kp = np.array([70.0, 12.0, 0.5])
        fit = kp + rng.multivariate_normal(np.zeros(3), kp_cov + fit_cov) * 0.5
        fused = fuse_outline_with_keypoints(tuple(kp), kp_cov, tuple(fit), fit_cov)
        assert fused is not None
        expected = whitened_least_squares([kp, fit], [kp_cov, fit_cov])
        # float64 solves of 3×3 systems with condition numbers under 1e4: 1e-9 m / rad is loose
        np.testing.assert_allclose([fused.x, fused.y, fused.yaw], expected, atol=1e-9)
        information = np.linalg.inv(kp_cov) + np.linalg.inv(fit_cov)
        np.testing.assert_allclose(fused.covariance @ information, np.eye(3), atol=1e-9)
        assert 0.0 <= fused.outline_share <= 1.0


def test_equal_independent_estimates_meet_halfway_and_the_yaw_wraps():
    cov = np.diag([0.01, 0.01, math.radians(0.3) ** 2])
    near_pi = math.pi - math.radians(0.2)
    fused = fuse_outline_with_keypoints((1.0, 2.0, near_pi), cov, (1.2, 2.0, -near_pi), cov)
    assert fused is not None
    assert fused.x == pytest.approx(1.1) and fused.y == pytest.approx(2.0)
    assert abs(abs(fused.yaw) - math.pi) < 1e-12  # halfway across ±180°, not through 0
    assert fused.outline_share == pytest.approx(0.5)
    np.testing.assert_allclose(fused.covariance, cov / 2, atol=1e-15)


def test_the_tighter_estimate_takes_most_of_the_weight():
    kp_cov = np.diag([0.04, 0.04, math.radians(1.0) ** 2])
    fit_cov = np.diag([0.0004, 0.0004, math.radians(0.1) ** 2])
    fused = fuse_outline_with_keypoints((0.0, 0.0, 0.0), kp_cov, (0.1, 0.0, math.radians(0.5)), fit_cov)
    assert fused.outline_share == pytest.approx(1.0 / (1.0 + 0.01))  # σ² 0.01 : 1
    assert math.degrees(fused.yaw) == pytest.approx(0.5 / 1.01)


def test_estimates_that_disagree_beyond_their_noise_are_not_combined():
    cov = np.diag([0.01, 0.01, math.radians(0.5) ** 2])
    # 25° apart with σ 0.5° each: χ² in the thousands, one of the two is wrong
    assert fuse_outline_with_keypoints((0.0, 0.0, 0.0), cov, (0.0, 0.0, math.radians(25.0)), cov) is None
    # a difference whose χ² is just under and just over the 99 % point of 3 degrees of freedom
    sigma = math.sqrt(0.02)  # of the difference: each estimate's variance 0.01 in x
    inside = fuse_outline_with_keypoints((0, 0, 0), cov, (0.99 * sigma * math.sqrt(CHI2_99_3DOF), 0, 0), cov)
    outside = fuse_outline_with_keypoints((0, 0, 0), cov, (1.01 * sigma * math.sqrt(CHI2_99_3DOF), 0, 0), cov)
    assert inside is not None and outside is None


@pytest.mark.parametrize(
    "bad",
    [None, np.full((3, 3), np.nan), np.diag([0.01, 0.01, np.inf]), np.diag([0.01, 0.01, 0.0])],
)
def test_a_keypoint_covariance_without_weight_leaves_the_fit_alone(bad):
    cov = np.diag([0.01, 0.01, 1e-4])
    assert fuse_outline_with_keypoints((0, 0, 0), bad, (0.1, 0, 0), cov) is None
    assert fuse_outline_with_keypoints((0, 0, 0), cov, (0.1, 0, 0), bad) is None


def _poses():
    """A keypoint pose and an outline fit of it 0.6° and 5 cm away, σ of the yaw 0.33° and 0.3°."""
    given = DeckPose(
        "A", "fa18", 70.0, 12.0, 180.0, covariance=np.diag([0.02, 0.003, math.radians(0.33) ** 2])
    )
    fit = replace(
        given,
        x=70.05,
        yaw_deg=180.6,
        covariance=np.diag([0.003, 0.001, math.radians(0.3) ** 2]),
        outline_px=0.4,
    )
    return given, fit


def test_the_refiner_combines_a_kept_fit_and_leaves_the_rest():
    given, fit = _poses()
    fused = OutlineRefiner(OutlineConfig(keypoint_covariance_inflation=1.0))._weighed(given, fit)
    assert 0.0 < wrap_deg(fused.yaw_deg - 180.0) < 0.6 and 0.3 < fused.outline_share < 0.7
    assert fused.outline_px == fit.outline_px  # the fit's record stays
    alone = OutlineRefiner(OutlineConfig(keypoint_covariance_inflation=None))._weighed(given, fit)
    assert alone is fit
    looser = OutlineRefiner(OutlineConfig(keypoint_covariance_inflation=4.0))._weighed(given, fit)
    # keypoints trusted less, more of the fit: σ² 0.33² × 4 against 0.3² → share 0.83
    assert looser.outline_share == pytest.approx(4 * 0.33**2 / (4 * 0.33**2 + 0.3**2), abs=1e-3)
    unrefined = replace(fit, outline_px=None)
    assert OutlineRefiner()._weighed(given, unrefined) is unrefined  # no fit: nothing to weigh
    turned = replace(fit, yaw_deg=205.0)  # 25° off the keypoints: the search's turned start won
    kept = OutlineRefiner()._weighed(given, turned)
    assert (kept.x, kept.yaw_deg) == (turned.x, turned.yaw_deg) and kept.outline_share == 1.0


def test_a_keypoint_covariance_inflation_of_zero_or_less_is_refused():
    for bad in (0.0, -1.0):
        with pytest.raises(ValueError, match="keypoint_covariance_inflation"):
            OutlineConfig(keypoint_covariance_inflation=bad)
