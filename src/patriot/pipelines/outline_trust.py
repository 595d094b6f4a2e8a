"""How much of an outline fit to take over the keypoint pose it refines: the two estimates of one
aircraft's (x, y, yaw) combined by their information (inverse covariance).

Both are Gauss–Newton estimates with a covariance from their own residuals and Jacobian: the
keypoint solve's σ²·(JᵀJ)⁻¹ over its keypoints in every camera (times the refiner's
``keypoint_covariance_inflation``), the outline fit's over its outline points (times its
``covariance_inflation``). Each covariance says how well its estimate
is determined by what enters it: how many cameras, how many keypoints or outline pixels, and how
far apart they lie in each image. An aircraft seen large in several cameras has an outline of
hundreds of well-spread pixels, whose yaw is pinned far tighter than by its keypoints (its
information dominates and the fused pose is the outline's); one seen small in a single far
camera, or cut by the image's edge, has a short outline whose yaw is determined no better than the
keypoints' (then the fused pose lies between them, each pulled by its own weight). The fused
covariance, ``(I_k + I_o)⁻¹``, is what the tracker is handed.

The two estimates come from one image, but from different features (interior keypoints found by a
network, the silhouette's edges), so their errors are taken as independent.

Where the two disagree beyond their covariances (Mahalanobis χ² of the difference over
``max_chi2``), one of them is grossly wrong (the keypoints' heading tens of degrees off, which the
outline search's turned starts put right, or a fit from the tracker's prediction): there is
nothing to average and the outline fit stands. A keypoint pose without a finite, positive-definite
covariance has no weight to give, and the outline fit stands too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2 as chi2_distribution

from patriot.records import wrap_rad

# χ² of 3 degrees of freedom at 99 % (11.34): a difference of (x, y, yaw) beyond it is not the two
# estimates' noise.
CHI2_99_3DOF = float(chi2_distribution.ppf(0.99, 3))


@dataclass(frozen=True)
class FusedPose:
    """The information-weighted pose: x, y (m), yaw (rad), covariance (3, 3) of (x, y, yaw);
    ``outline_share``: the weight of the outline fit in the fused yaw, in [0, 1] (1: the outline's
    yaw, 0: the keypoints'); ``chi2``: the Mahalanobis χ² of the two estimates' difference."""

    x: float
    y: float
    yaw: float
    covariance: np.ndarray
    outline_share: float
    chi2: float


def _information(covariance: np.ndarray | None) -> np.ndarray | None:
    """The inverse of a (3, 3) covariance, or None where it is missing, not finite or not
    positive definite (a singular solve, a heading it did not measure)."""
    if covariance is None:
        return None
    cov = np.asarray(covariance, dtype=float).reshape(3, 3)
    if not np.all(np.isfinite(cov)):
        return None
    cov = 0.5 * (cov + cov.T)
    if np.linalg.eigvalsh(cov).min() <= 0.0:
        return None
    return np.linalg.inv(cov)


def fuse_outline_with_keypoints(
    keypoint: tuple[float, float, float],
    keypoint_covariance: np.ndarray | None,
    outline: tuple[float, float, float],
    outline_covariance: np.ndarray | None,
    max_chi2: float = CHI2_99_3DOF,
) -> FusedPose | None:
    """The keypoint pose and the outline fit, each (x m, y m, yaw rad) with its (3, 3) covariance,
    combined by their information (module doc); None where the outline fit should stand alone:
    either covariance unusable, or the two disagreeing by more than ``max_chi2``. Yaw differences
    are taken on the circle; the fused yaw is in (-π, π]."""
    keypoint_information = _information(keypoint_covariance)
    outline_information = _information(outline_covariance)
    if keypoint_information is None or outline_information is None:
        return None
    start = np.asarray(keypoint, dtype=float)
    difference = np.asarray(outline, dtype=float) - start
    difference[2] = wrap_rad(float(difference[2]))
    combined = np.asarray(keypoint_covariance, float) + np.asarray(outline_covariance, float)
    chi2 = float(difference @ np.linalg.solve(combined, difference))
    if chi2 > max_chi2:
        return None
    covariance = np.linalg.inv(keypoint_information + outline_information)
    covariance = 0.5 * (covariance + covariance.T)
    fused = start + covariance @ outline_information @ difference
    share = float((covariance @ outline_information)[2, 2])
    return FusedPose(
        x=float(fused[0]),
        y=float(fused[1]),
        yaw=wrap_rad(float(fused[2])),
        covariance=covariance,
        outline_share=min(max(share, 0.0), 1.0),
        chi2=chi2,
    )
