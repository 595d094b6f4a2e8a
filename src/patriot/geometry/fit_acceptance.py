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

The model itself is known only so far: a real airframe departs from its type's model by a few
per cent (part scales, stores, antennas; :mod:`patriot.synth.meshes.airframe` renders such
departures), which moves a keypoint by that fraction of its distance from the aircraft's centre
in the image, the same in every frame. Each keypoint's variance is the network's σ² plus that
error's, (:data:`MODEL_ERROR_FRACTION` × its distance from its set's centroid)²: a 15 m aircraft
200 px long in the image may be off by 3 px at its nose without refusing it, while the scatter of
keypoints no model explains (tens of pixels over a box a few tens of pixels wide) stays far
beyond the law.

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
#: How far a real airframe's keypoints may lie from its type's model, as a fraction of their
#: distance from the aircraft's centre in the image: the renderer's airframe departures (part
#: scales 2–4 % off), as a CAD outline departs from a weathered airframe.
MODEL_ERROR_FRACTION = 0.03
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
    model_error_px2: np.ndarray | None = None,
) -> FitAcceptance:
    """The test (module doc) of ``weighted_residuals`` (n, 2) px, √confidence × the x and y
    reprojection residual of every used keypoint at the solved pose
    (:func:`patriot.geometry.deck_pose_batch.weighted_residuals`), of which ``inliers`` (n,) bool
    are the solver's inliers, seen in images ``width_px`` wide (σ scales with it).
    ``model_error_px2`` (n,): each row's variance from the model's own error, px², times the
    row's confidence as the residuals are (:func:`model_error_variance`; None: none)."""
    if not 0.0 < false_alarm < 1.0:
        raise ValueError(f"false_alarm must be in (0, 1), got {false_alarm!r}")
    if not (width_px > 0 and sigma_px > 0):
        raise ValueError("width_px and sigma_px must be > 0")
    residuals = np.asarray(weighted_residuals, dtype=float).reshape(-1, 2)
    inliers = np.asarray(inliers, dtype=bool).reshape(-1)
    if len(inliers) != len(residuals):
        raise ValueError(f"{len(inliers)} inlier flags for {len(residuals)} residual rows")
    sigma = sigma_px * width_px / REFERENCE_WIDTH_PX
    extra = (
        np.zeros(len(residuals))
        if model_error_px2 is None
        else np.asarray(model_error_px2, float).reshape(-1)
    )
    if len(extra) != len(residuals):
        raise ValueError(f"{len(extra)} model error variances for {len(residuals)} residual rows")
    dof = 2 * int(inliers.sum()) - UNKNOWNS
    variance = sigma**2 + extra[inliers]
    total = float(np.sum(np.sum(residuals[inliers] ** 2, axis=1) / variance))
    limit = float(chi2.ppf(1.0 - false_alarm, dof)) if dof > 0 else float("inf")
    return FitAcceptance(total, dof, limit)


def model_error_variance(
    pixels: np.ndarray, weights: np.ndarray, fraction: float = MODEL_ERROR_FRACTION
) -> np.ndarray:
    """(n,) px²: for one camera's n used keypoints at ``pixels`` (n, 2) with confidences
    ``weights`` (n,), each one's variance from the model's own error (module doc), times its
    confidence (the residuals' weighting): weight · (fraction · its distance from the weighted
    centroid)²."""
    pixels = np.asarray(pixels, dtype=float).reshape(-1, 2)
    weights = np.asarray(weights, dtype=float).reshape(-1)
    if not len(pixels):
        return np.zeros(0)
    centre = np.average(pixels, axis=0, weights=np.maximum(weights, 1e-12))
    distance = np.linalg.norm(pixels - centre, axis=1)
    return weights * (fraction * distance) ** 2
