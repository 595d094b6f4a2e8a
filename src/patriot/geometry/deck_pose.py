"""Deck-constrained pose: only (x, y, yaw) free, the aircraft level on the deck, all cameras at once.

An aircraft on deck stands on its gear (z = 0, level), so of the 6 degrees of freedom of a PnP pose
only three are unknown. :func:`solve_deck_pose` estimates them from the keypoints of every camera
that saw the aircraft together:

1. **Closed-form seed** (when ``init`` is None). Each keypoint's pixel ray is intersected with the
   horizontal plane at that keypoint's model height (:func:`pixel_rays`), giving a deck point that
   corresponds to the model keypoint's (x, y). A pair of such correspondences fixes a 2D rigid motion;
   pairs are scored MSAC-style by their truncated reprojection error over all keypoints of all
   cameras (RANSAC on pairs, robust to wrong keypoints), and the best pair's consensus set is
   aligned by weighted 2D Procrustes (:func:`patriot.geometry.pose.align_rigid`).
2. **Robust refinement**: ``scipy.optimize.least_squares`` (trust-region reflective, analytic
   Jacobian) of the reprojection residuals ``sqrt(weight)·(project(R_z(yaw)·M + [x, y, 0]) − pixel)``
   with a Cauchy (or Huber, ...) loss of scale ``f_scale_px``.
3. **Outliers**: keypoints whose weighted error exceeds ``max(3·f_scale_px, 3.5·σ̂)`` (σ̂ the
   median-based noise scale) are rejected and the fit is repeated on the inliers; the covariance is
   σ²·(JᵀJ)⁻¹ over the inliers.

Example (``observe_keypoints`` makes noise-free views; a pipeline passes its detected keypoints)::

    >>> from patriot.assets import load_aircraft
    >>> from patriot.geometry.rigs import load_rig
    >>> from patriot.geometry.pose import observe_keypoints
    >>> model = load_aircraft("fa18").points("spread")
    >>> views = observe_keypoints(load_rig("island"), model, 150.0, 5.0, 0.5)
    >>> solution = solve_deck_pose(views, model)
    >>> solution.success, round(solution.x, 6), round(solution.y, 6), round(solution.yaw_deg, 4)
    (True, 150.0, 5.0, 28.6479)
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.optimize import least_squares

from patriot.geometry.camera import intersect_rays_with_plane, pixel_rays
from patriot.geometry.pose import (
    DeckFit,
    KeypointObservation,
    ObservationRows,
    PoseSolution,
    align_rigid,
    covariance_from_jacobian,
    planar_pose_to_deck,
    planar_poses_to_deck,
    project_rows,
    validate_model_points,
)
from patriot.records import wrap_rad

METHOD = "deck"
SEED_THRESHOLD_PX = 10.0  # truncation of the MSAC score of seed hypotheses
MAX_SEED_PAIRS = 160  # all pairs when there are fewer, else a seeded random sample
MIN_PAIR_BASELINE_M = 1.0  # model keypoints closer than this in (x, y) give no usable heading
RAYLEIGH_MEDIAN = math.sqrt(2 * math.log(2))  # median of ‖e‖ for 2D Gaussian e with unit σ
# The solver's noise model: a Cauchy (Lorentzian) density of scale F_SCALE_PX for each x and y
# residual of a keypoint of weight 1 (a keypoint of confidence w: scale F_SCALE_PX / √w). Its
# negative log-likelihood, log(1 + r²/F_SCALE_PX²) a component, is the loss the refinement minimises.
LOSS = "cauchy"
F_SCALE_PX = 1.5


def solve_deck_pose(
    observations: list[KeypointObservation],
    model_points: np.ndarray,
    *,
    init: tuple[float, float, float] | None = None,
    loss: str = LOSS,
    f_scale_px: float = F_SCALE_PX,
    min_keypoints: int = 4,
) -> PoseSolution:
    """Solve (x m, y m, yaw rad) of a level aircraft on the deck from keypoints in any cameras.

    observations: one per camera; model_points: (k, 3) model-frame keypoints (metres).
    init: optional (x, y, yaw) start (e.g. a tracker's prediction) instead of the closed-form seed.
    loss: a ``scipy.optimize.least_squares`` loss ("cauchy", "huber", "soft_l1", "linear", ...);
    f_scale_px: its inlier scale in pixels. Fewer than ``min_keypoints`` used (or inlier) keypoint
    rows, no seed, points behind a camera, or no convergence give ``success=False``.
    """
    model_points = validate_model_points(model_points, observations)
    if min_keypoints < 2:
        raise ValueError("min_keypoints must be at least 2")
    rows = ObservationRows.stack(observations)
    if len(rows) < min_keypoints:
        return PoseSolution.failed(METHOD, observations, f"{len(rows)} keypoints used, need {min_keypoints}")
    if init is None:
        seed = seed_deck_pose(observations, rows, model_points)
        if seed is None:
            return PoseSolution.failed(METHOD, observations, "no seed: keypoint rays miss the deck")
    else:
        seed = np.asarray(init, dtype=float).reshape(3)

    everything = np.ones(len(rows), dtype=bool)
    fit = _refine(rows, model_points, seed, everything, loss, f_scale_px)
    errors = _weighted_errors(rows, model_points, fit.x)
    sigma_px = float(np.median(errors)) / RAYLEIGH_MEDIAN
    threshold_px = max(3.0 * f_scale_px, 3.5 * sigma_px)
    inlier = errors <= threshold_px
    if not inlier.all() and inlier.sum() >= min_keypoints:
        fit = _refine(rows, model_points, fit.x, inlier, loss, f_scale_px)
        inlier = _weighted_errors(rows, model_points, fit.x) <= threshold_px
    if fit.status <= 0:
        return PoseSolution.failed(METHOD, observations, f"least squares did not converge ({fit.message})")
    if inlier.sum() < min_keypoints:
        return PoseSolution.failed(
            METHOD, observations, f"{inlier.sum()} inlier keypoints, need {min_keypoints}"
        )

    x, y, yaw = (float(v) for v in fit.x)
    residuals, jacobian, depth = residuals_and_jacobian(rows, model_points, fit.x)
    if np.any(depth[inlier] <= 0):
        return PoseSolution.failed(METHOD, observations, "inlier keypoints behind the camera")
    pixel_errors = np.linalg.norm(residuals.reshape(-1, 2), axis=1) / np.sqrt(rows.weights)
    inlier_components = np.repeat(inlier, 2)
    covariance = covariance_from_jacobian(jacobian[inlier_components], residuals[inlier_components])
    return PoseSolution(
        x=x,
        y=y,
        yaw=wrap_rad(yaw),
        covariance=covariance,
        residuals_px=pixel_errors,
        inlier_mask=rows.inlier_masks(observations, inlier),
        rms_px=float(np.sqrt(np.mean(pixel_errors[inlier] ** 2))),
        success=bool(np.all(np.isfinite(covariance))),
        method=METHOD,
        reason=None if np.all(np.isfinite(covariance)) else "singular Jacobian",
        deck_fit=DeckFit(
            seed=np.array(seed, dtype=float),
            sigma_px=sigma_px,
            inlier_threshold_px=threshold_px,
            nfev=int(fit.nfev),
        ),
    )


def seed_deck_pose(
    observations: list[KeypointObservation],
    rows: ObservationRows,
    model_points: np.ndarray,
    rng: np.random.Generator | None = None,
) -> np.ndarray | None:
    """Closed-form (x, y, yaw) start: rays ∩ keypoint-height planes, RANSAC on pairs, 2D Procrustes.

    Returns (3,) or None when fewer than two rays meet their plane in front of the camera.
    """
    deck_xy = _rays_on_keypoint_planes(observations, rows, model_points)
    valid = np.flatnonzero(np.all(np.isfinite(deck_xy), axis=1))
    if len(valid) < 2:
        return None
    pairs = np.array(list(itertools.combinations(valid, 2)))
    baseline = np.linalg.norm(
        model_points[rows.keypoint[pairs[:, 1]], :2] - model_points[rows.keypoint[pairs[:, 0]], :2], axis=1
    )
    pairs = pairs[baseline >= MIN_PAIR_BASELINE_M]
    if len(pairs) == 0:
        return None
    if len(pairs) > MAX_SEED_PAIRS:
        rng = np.random.default_rng(0) if rng is None else rng
        pairs = pairs[rng.choice(len(pairs), MAX_SEED_PAIRS, replace=False)]

    model_xy = model_points[rows.keypoint, :2]
    hypotheses = rigid_motions_from_pairs(
        model_xy[pairs[:, 0]], model_xy[pairs[:, 1]], deck_xy[pairs[:, 0]], deck_xy[pairs[:, 1]]
    )

    costs, inliers = _msac_scores(rows, model_points, hypotheses)
    best = int(np.argmin(costs))
    consensus = np.flatnonzero(inliers[best] & np.all(np.isfinite(deck_xy), axis=1))
    if len(consensus) < 2:
        return hypotheses[best]
    R, t = align_rigid(model_xy[consensus], deck_xy[consensus], rows.weights[consensus])
    procrustes = np.array([t[0], t[1], math.atan2(R[1, 0], R[0, 0])])
    procrustes_cost, _ = _msac_scores(rows, model_points, procrustes[None, :])
    return procrustes if procrustes_cost[0] <= costs[best] else hypotheses[best]


def rigid_motions_from_pairs(
    model_a: np.ndarray, model_b: np.ndarray, deck_a: np.ndarray, deck_b: np.ndarray
) -> np.ndarray:
    """The 2D rigid motions (H, 3) (x m, y m, yaw rad) taking each pair of model points (H, 2),
    (H, 2) onto its pair of deck points: the heading of the segment, its midpoint matched (so a
    pair whose deck distance differs from the model's splits the difference)."""
    source, target = model_b - model_a, deck_b - deck_a
    yaw = np.arctan2(
        source[:, 0] * target[:, 1] - source[:, 1] * target[:, 0], np.sum(source * target, axis=1)
    )
    c, s = np.cos(yaw), np.sin(yaw)
    source_mid, target_mid = 0.5 * (model_a + model_b), 0.5 * (deck_a + deck_b)
    x = target_mid[:, 0] - (c * source_mid[:, 0] - s * source_mid[:, 1])
    y = target_mid[:, 1] - (s * source_mid[:, 0] + c * source_mid[:, 1])
    return np.column_stack([x, y, yaw])


def _rays_on_keypoint_planes(
    observations: list[KeypointObservation], rows: ObservationRows, model_points: np.ndarray
) -> np.ndarray:
    """(n, 2) deck (x, y) where each row's pixel ray meets the plane z = its model keypoint's height."""
    origins, directions = [], []
    for observation in observations:
        used = observation.used
        origin, rays = pixel_rays(observation.camera, observation.pixels[used])
        origins.append(np.broadcast_to(origin, rays.shape))
        directions.append(rays)
    origin = np.concatenate(origins) if origins else np.zeros((0, 3))
    direction = np.concatenate(directions) if directions else np.zeros((0, 3))
    return intersect_rays_with_plane(origin, direction, model_points[rows.keypoint, 2])[:, :2]


def _msac_scores(
    rows: ObservationRows, model_points: np.ndarray, hypotheses: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Truncated weighted squared reprojection error (H,) of (H, 3) poses, and their (H, n) inliers."""
    points = planar_poses_to_deck(model_points[rows.keypoint], hypotheses)  # (H, n, 3)
    pixels, depth, _ = project_rows(rows, points, with_jacobian=False)
    squared = np.sum((pixels - rows.pixels) ** 2, axis=-1)
    squared = np.where((depth > 0) & np.isfinite(squared), squared, np.inf)
    inliers = squared < SEED_THRESHOLD_PX**2
    costs = np.minimum(squared, SEED_THRESHOLD_PX**2) @ rows.weights
    return costs, inliers


def residuals_and_jacobian(
    rows: ObservationRows, model_points: np.ndarray, params: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted residuals (2n,), their Jacobian (2n, 3) w.r.t. (x, y, yaw), and depth (n,)."""
    x, y, yaw = params
    rotated = planar_pose_to_deck(model_points[rows.keypoint], 0.0, 0.0, yaw)
    pixels, depth, d_pixel = project_rows(rows, rotated + np.array([x, y, 0.0]))
    sqrt_w = np.sqrt(rows.weights)[:, None]
    residuals = (pixels - rows.pixels) * sqrt_w
    d_yaw = np.column_stack([-rotated[:, 1], rotated[:, 0], np.zeros(len(rotated))])  # dX/dyaw
    jacobian = np.stack([d_pixel[:, :, 0], d_pixel[:, :, 1], np.einsum("nij,nj->ni", d_pixel, d_yaw)], axis=2)
    return residuals.reshape(-1), (jacobian * sqrt_w[:, :, None]).reshape(-1, 3), depth


def _weighted_errors(rows: ObservationRows, model_points: np.ndarray, params: np.ndarray) -> np.ndarray:
    """(n,) sqrt(weight)·‖reprojection error‖ px; inf behind the camera."""
    residuals, _, depth = residuals_and_jacobian(rows, model_points, params)
    errors = np.linalg.norm(residuals.reshape(-1, 2), axis=1)
    return np.where((depth > 0) & np.isfinite(errors), errors, np.inf)


def _refine(
    rows: ObservationRows,
    model_points: np.ndarray,
    start: np.ndarray,
    subset: np.ndarray,
    loss: str,
    f_scale_px: float,
):
    """Robust least squares of the reprojection residuals of the rows in ``subset`` from ``start``."""
    chosen = rows.take(np.flatnonzero(subset))
    last: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def evaluate(params: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        key = params.tobytes()  # least_squares asks for f and J at the same point: compute once
        if key not in last:
            last.clear()
            last[key] = residuals_and_jacobian(chosen, model_points, params)
        return last[key]

    def residuals(params: np.ndarray) -> np.ndarray:
        return evaluate(params)[0]

    def jacobian(params: np.ndarray) -> np.ndarray:
        return evaluate(params)[1]

    return least_squares(
        residuals,
        np.asarray(start, dtype=float),
        jac=jacobian,
        method="trf",
        loss=loss,
        f_scale=f_scale_px,
        x_scale="jac",
        ftol=1e-12,
        xtol=1e-12,
        gtol=1e-12,
        max_nfev=200,
    )
