"""Whether a deck solve's pose explains its keypoints: a chi-square test of its inliers' residuals.

A network finds a keypoint it sees to a few pixels: the pipelines' keypoint noise model is a
Gaussian of σ = :data:`KEYPOINT_SIGMA_PX` per pixel coordinate at the 960-pixel-wide evaluation
scale (the σ the tracker's keypoint update gives unsolved keypoints,
:data:`patriot.pipelines.solving.UNSOLVED_SIGMA_PX`), σ / √confidence for a keypoint of that
confidence, and in proportion to the image width at other scales (a keypoint's error is a
fraction of the aircraft's size in the image). At the right pose of the right model, the
weighted squared residuals of the solver's inliers, Σ confidence·‖e‖² / σ², follow a chi-square
law of 2·n − 3 degrees of freedom (n inliers, three unknowns fitted). A pose whose sum is beyond
the law's ``1 − false_alarm`` quantile does not explain the keypoints: another object, or none,
made them. Inliers only: the solver's outlier rejection keeps a few wrong keypoints of a real
aircraft (a heatmap's wrong peak) from refusing its fit, while keypoints that no model explains
are bad all over, and the solver's adaptive threshold (3.5 × the fit's own median-based σ̂) keeps
them as inliers.

The solver's own loss (a Cauchy of scale :data:`patriot.geometry.deck_pose.F_SCALE_PX`) is no
test: its tails are so heavy that keypoints scattered at 15–25 px RMS are as likely under it as
the model says keypoints are, while a right fit's keypoints are far likelier.

>>> import numpy as np
>>> inliers = np.ones(10, dtype=bool)
>>> fit_acceptance(np.full((10, 2), 2.0), inliers, width_px=960).explained   # 2 px: within the noise
True
>>> fit_acceptance(np.full((10, 2), 8.0), inliers, width_px=960).explained   # 8 px on every keypoint
False
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

#: σ (px, per coordinate) of a network's keypoint at the evaluation scale, :data:`REFERENCE_WIDTH_PX`.
KEYPOINT_SIGMA_PX = 3.0
REFERENCE_WIDTH_PX = 960
#: The rate at which the fit of keypoints that do follow the noise model is refused: the tracker's
#: false-alarm rate for gating keypoints (``TrackerConfig.keypoint_gate_false_alarm``).
FALSE_ALARM = 1e-3
UNKNOWNS = 3  # x, y, yaw


@dataclass(frozen=True)
class FitAcceptance:
    """The test of one fit (module doc): ``chi_square`` the inliers' weighted squared residuals
    over σ², ``dof`` its degrees of freedom, ``limit`` the law's ``1 − false_alarm`` quantile
    (inf where there are too few inliers to test)."""

    chi_square: float
    dof: int
    limit: float

    @property
    def explained(self) -> bool:
        """Whether the pose explains the keypoints (the sum within the limit)."""
        return self.chi_square <= self.limit


def fit_acceptance(
    weighted_residuals: np.ndarray,
    inliers: np.ndarray,
    width_px: float,
    sigma_px: float = KEYPOINT_SIGMA_PX,
    false_alarm: float = FALSE_ALARM,
) -> FitAcceptance:
    """The test (module doc) of ``weighted_residuals`` (n, 2) px, √confidence × the x and y
    reprojection residual of every used keypoint at the solved pose
    (:func:`patriot.geometry.deck_pose_batch.weighted_residuals`), of which ``inliers`` (n,) bool
    are the solver's inliers, seen in images ``width_px`` wide (σ scales with it)."""
    if not 0.0 < false_alarm < 1.0:
        raise ValueError(f"false_alarm must be in (0, 1), got {false_alarm!r}")
    if not (width_px > 0 and sigma_px > 0):
        raise ValueError("width_px and sigma_px must be > 0")
    residuals = np.asarray(weighted_residuals, dtype=float).reshape(-1, 2)
    inliers = np.asarray(inliers, dtype=bool).reshape(-1)
    if len(inliers) != len(residuals):
        raise ValueError(f"{len(inliers)} inlier flags for {len(residuals)} residual rows")
    sigma = sigma_px * width_px / REFERENCE_WIDTH_PX
    dof = 2 * int(inliers.sum()) - UNKNOWNS
    total = float(np.sum(residuals[inliers] ** 2) / sigma**2)
    limit = float(chi2.ppf(1.0 - false_alarm, dof)) if dof > 0 else float("inf")
    return FitAcceptance(total, dof, limit)
