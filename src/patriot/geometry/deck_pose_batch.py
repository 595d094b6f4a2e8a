"""Deck-constrained (x, y, yaw) poses of many aircraft at once: one vectorised robust solve.

:func:`solve_deck_poses` returns, for each :class:`DeckPoseProblem`, what
:func:`patriot.geometry.deck_pose.solve_deck_pose` returns for it alone: the same objective (the
robust loss of each x and y weighted reprojection residual, as scipy applies it), the same seed
(:func:`~patriot.geometry.deck_pose.seed_deck_pose` per problem), the same outlier rule
(``max(3·f_scale_px, 3.5·σ̂)``, refit on the inliers), covariance over the inliers, failure reasons,
``success`` and :class:`~patriot.geometry.pose.DeckFit`. The scipy solver stays the reference: the
tests hold this one to it (x, y within 1e-4 m, yaw within 1e-5 rad, same inliers, covariance within
1e-3). One difference: residuals that are not finite at the start (a NaN ``init``) fail the
problem, where scipy raises.

Why hand-written instead of ``scipy.optimize.least_squares``: a time step with 40 aircraft is ~90
solves (two wing models each) of 3 unknowns and ~17 rows, where scipy's per-call and per-iteration
overhead and NumPy's small-array overhead are nearly all the time. Here all problems' rows are
stacked into one :class:`~patriot.geometry.pose.ObservationRows` with the problem of each row, an
iteration is one :func:`~patriot.geometry.pose.project_rows` call for all of them, the per-problem
3×3 normal equations are summed by ``np.bincount``, and Levenberg–Marquardt damping and convergence
are per problem (see :func:`_refine`). ``benchmarks/solver_batch.py`` (OMP_NUM_THREADS=1, a 2-core
machine loaded by two trainings): refining the 92 per-camera problems of 40 aircraft takes 30 ms
instead of scipy's 302 ms (10×; 3.3× for the 6 problems of 2 aircraft), and ``solve_keypoint_sets``
112 ms instead of 425 ms (3.8×; 2 aircraft: 2.0×). What is left is mostly the per-problem seed (69
of the 112 ms), whose MSAC scoring is real work (136 hypotheses × 17 rows each): vectorising it
over the problems (padded) gave only 69 → 55 ms, not worth a second copy of the seed.

A problem's answer does not depend on the other problems in its batch.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from patriot.geometry.deck_pose import (
    F_SCALE_PX,
    LOSS,
    METHOD,
    RAYLEIGH_MEDIAN,
    seed_deck_pose,
    solve_deck_pose,
)
from patriot.geometry.pose import (
    DeckFit,
    KeypointObservation,
    ObservationRows,
    PoseSolution,
    covariance_from_jacobian,
    project_rows,
    validate_model_points,
)
from patriot.records import wrap_rad

MAX_NFEV = 200  # as the reference's least_squares(max_nfev=200)
XTOL = 1e-12  # converged when ‖step‖ <= XTOL·(XTOL + ‖(x, y, yaw)‖)
FTOL = 1e-12  # ... or when an accepted step lowers the cost by <= FTOL·cost
CURVATURE_FLOOR = 0.1  # H >= CURVATURE_FLOOR·ρ' (see _refine)
Loss = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
# Robust losses: ρ(z), ρ'(z), ρ''(z) of z = (r / f_scale)², as scipy's least_squares defines them.
LOSSES: dict[str, Loss] = {
    "linear": lambda z: (z, np.ones_like(z), np.zeros_like(z)),
    "huber": lambda z: (
        np.where(z <= 1, z, 2 * np.sqrt(np.maximum(z, 1)) - 1),
        1 / np.sqrt(np.maximum(z, 1)),
        np.where(z <= 1, 0.0, -0.5 * np.maximum(z, 1) ** -1.5),
    ),
    "soft_l1": lambda z: (2 * (np.sqrt(1 + z) - 1), 1 / np.sqrt(1 + z), -0.5 * (1 + z) ** -1.5),
    "cauchy": lambda z: (np.log1p(z), 1 / (1 + z), -1 / (1 + z) ** 2),
    "arctan": lambda z: (np.arctan(z), 1 / (1 + z * z), -2 * z / (1 + z * z) ** 2),
}


@dataclass
class DeckPoseProblem:
    """One aircraft to solve: its keypoints in every camera that saw it, and its model.

    observations: one per camera; model_points: (k, 3) model-frame keypoints, metres;
    init: optional (x m, y m, yaw rad) start (e.g. a fused pose) instead of the closed-form seed.
    """

    observations: list[KeypointObservation]
    model_points: np.ndarray
    init: tuple[float, float, float] | None = None


def solve_deck_poses(
    problems: list[DeckPoseProblem],
    *,
    loss: str = LOSS,
    f_scale_px: float = F_SCALE_PX,
    min_keypoints: int = 4,
) -> list[PoseSolution]:
    """Solve every problem as :func:`solve_deck_pose` would, all of them vectorised together.

    loss: "linear", "huber", "soft_l1", "cauchy" or "arctan" (ValueError otherwise); f_scale_px its
    inlier scale in pixels. Returns one :class:`PoseSolution` per problem, in order.
    """
    if loss not in LOSSES:
        raise ValueError(f"loss must be one of {sorted(LOSSES)}, got {loss!r}")
    if min_keypoints < 2:
        raise ValueError("min_keypoints must be at least 2")
    results: list[PoseSolution | None] = [None] * len(problems)
    todo, stacked, models, seeds = [], [], [], []
    for index, problem in enumerate(problems):
        model_points = validate_model_points(problem.model_points, problem.observations)
        rows = ObservationRows.stack(problem.observations)
        if len(rows) < min_keypoints:
            reason = f"{len(rows)} keypoints used, need {min_keypoints}"
            results[index] = PoseSolution.failed(METHOD, problem.observations, reason)
            continue
        if problem.init is None:
            seed = seed_deck_pose(problem.observations, rows, model_points)
            if seed is None:
                reason = "no seed: keypoint rays miss the deck"
                results[index] = PoseSolution.failed(METHOD, problem.observations, reason)
                continue
        else:
            seed = np.asarray(problem.init, dtype=float).reshape(3)
        todo.append(index)
        stacked.append(rows)
        models.append(model_points[rows.keypoint])
        seeds.append(seed)
    if not todo:
        return results  # type: ignore[return-value]

    fields = ObservationRows.__dataclass_fields__
    rows = ObservationRows(**{name: np.concatenate([getattr(r, name) for r in stacked]) for name in fields})
    counts = np.array([len(r) for r in stacked])
    problem = np.repeat(np.arange(len(todo)), counts)
    model = np.concatenate(models)
    rho = LOSSES[loss]
    fit, converged, nfev = _refine(rows, problem, model, np.array(seeds), rho, f_scale_px)
    errors = _weighted_errors(rows, problem, model, fit)
    sigma_px = _segment_medians(errors, problem, counts) / RAYLEIGH_MEDIAN
    threshold_px = np.maximum(3.0 * f_scale_px, 3.5 * sigma_px)
    inlier = errors <= threshold_px[problem]
    n_inliers = np.bincount(problem, weights=inlier, minlength=len(todo))
    refit = (n_inliers < counts) & (n_inliers >= min_keypoints)
    if refit.any():
        chosen = np.flatnonzero(refit[problem] & inlier)
        renumbered = (np.cumsum(refit) - 1)[problem[chosen]]
        again = _refine(rows.take(chosen), renumbered, model[chosen], fit[refit], rho, f_scale_px)
        fit[refit], converged[refit], nfev[refit] = again
        again_rows = refit[problem]
        errors = _weighted_errors(rows, problem, model, fit)
        inlier[again_rows] = errors[again_rows] <= threshold_px[problem][again_rows]

    residuals, jacobian, depth = _residuals_and_jacobian(rows, problem, model, fit)
    pixel_errors = np.linalg.norm(residuals, axis=1) / np.sqrt(rows.weights)
    starts = np.concatenate([[0], np.cumsum(counts)])
    for j, index in enumerate(todo):
        observations, part = problems[index].observations, slice(starts[j], starts[j + 1])
        used, good = inlier[part], int(inlier[part].sum())
        if not converged[j]:
            reason = f"least squares did not converge (no convergence in {MAX_NFEV} evaluations)"
            results[index] = PoseSolution.failed(METHOD, observations, reason)
        elif good < min_keypoints:
            reason = f"{good} inlier keypoints, need {min_keypoints}"
            results[index] = PoseSolution.failed(METHOD, observations, reason)
        elif np.any(depth[part][used] <= 0):
            results[index] = PoseSolution.failed(METHOD, observations, "inlier keypoints behind the camera")
        else:
            covariance = covariance_from_jacobian(
                jacobian[part][used].reshape(-1, 3), residuals[part][used].reshape(-1)
            )
            finite = bool(np.all(np.isfinite(covariance)))
            results[index] = PoseSolution(
                x=float(fit[j, 0]),
                y=float(fit[j, 1]),
                yaw=wrap_rad(float(fit[j, 2])),
                covariance=covariance,
                residuals_px=pixel_errors[part],
                inlier_mask=stacked[j].inlier_masks(observations, used),
                rms_px=float(np.sqrt(np.mean(pixel_errors[part][used] ** 2))),
                success=finite,
                method=METHOD,
                reason=None if finite else "singular Jacobian",
                deck_fit=DeckFit(
                    seed=np.array(seeds[j], dtype=float),
                    sigma_px=float(sigma_px[j]),
                    inlier_threshold_px=float(threshold_px[j]),
                    nfev=int(nfev[j]),
                ),
            )
    return results  # type: ignore[return-value]


def solve_deck_poses_scipy(problems: list[DeckPoseProblem], **options) -> list[PoseSolution]:
    """The reference: :func:`solve_deck_pose` (scipy) on each problem alone, same arguments."""
    return [solve_deck_pose(p.observations, p.model_points, init=p.init, **options) for p in problems]


def negative_log_likelihood(
    problem: DeckPoseProblem, solution: PoseSolution, *, loss: str = LOSS, f_scale_px: float = F_SCALE_PX
) -> float:
    """How badly ``solution``'s pose explains every used keypoint of ``problem`` (nats): the robust
    cost Σ ρ(rᵢ² / f_scale_px²) over the x and y weighted residual of each used row, inliers and
    the rows the solver rejected alike, at the solved pose.

    With the solver's loss (Cauchy, :data:`patriot.geometry.deck_pose.LOSS`) and scale this is the
    negative log-likelihood of the keypoints under the solver's own noise model, up to a constant
    that depends on the rows and their weights only: poses of different aircraft models fitted to
    the same keypoints compare by it directly (each has the same three unknowns). An outlier costs
    about 2·log(r / f_scale_px), so neither one wrong keypoint nor a pose that rejects many decides
    alone. inf for a failed solution or a row behind its camera.
    """
    if loss not in LOSSES:
        raise ValueError(f"loss must be one of {sorted(LOSSES)}, got {loss!r}")
    residuals = weighted_residuals(problem, solution)
    if residuals is None:
        return math.inf
    return float(LOSSES[loss](residuals**2 / f_scale_px**2)[0].sum())


def weighted_residuals(problem: DeckPoseProblem, solution: PoseSolution) -> np.ndarray | None:
    """(n, 2) px: the x and y reprojection residual of each of the n used keypoint rows of
    ``problem`` at ``solution``'s pose, times √weight (the residuals the solver's loss is taken
    of), inliers and the rows the solver rejected alike; None for a failed solution or a row
    behind its camera."""
    if not solution.success:
        return None
    model_points = validate_model_points(problem.model_points, problem.observations)
    rows = ObservationRows.stack(problem.observations)
    if len(rows) == 0:
        return np.zeros((0, 2))
    pose = np.array([[solution.x, solution.y, solution.yaw]], dtype=float)
    residuals, _, depth = _residuals_and_jacobian(
        rows, np.zeros(len(rows), dtype=int), model_points[rows.keypoint], pose
    )
    if np.any(depth <= 0) or not np.all(np.isfinite(residuals)):
        return None
    return residuals


def _rows_of(keep: np.ndarray, problem: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the rows of the problems where ``keep`` (P,) bool, and their renumbered problems."""
    index = np.flatnonzero(keep[problem])
    return index, (np.cumsum(keep) - 1)[problem[index]]


def _per_problem(values: np.ndarray, problem: np.ndarray, count: int) -> np.ndarray:
    """Sums of the (n, m) rows' values per problem: (count, m), one ``np.bincount``."""
    m = values.shape[1]
    index = (problem[:, None] * m + np.arange(m)).reshape(-1)
    return np.bincount(index, weights=values.reshape(-1), minlength=count * m).reshape(count, m)


def _segment_medians(values: np.ndarray, problem: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """np.median of each problem's values (rows grouped by problem, counts (P,) > 0): (P,)."""
    ordered = values[np.lexsort((values, problem))]
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    return 0.5 * (ordered[starts + (counts - 1) // 2] + ordered[starts + counts // 2])


def _residuals_and_jacobian(
    rows: ObservationRows, problem: np.ndarray, model: np.ndarray, params: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted residuals (n, 2) px, their Jacobian (n, 2, 3) w.r.t. each row's problem's (x, y, yaw)
    (params (P, 3) m, m, rad; model (n, 3) each row's model point, m) and depth (n,) m."""
    x, y, yaw = params[problem].T
    c, s = np.cos(yaw), np.sin(yaw)
    rotated_x = c * model[:, 0] - s * model[:, 1]
    rotated_y = s * model[:, 0] + c * model[:, 1]
    points = np.column_stack([rotated_x + x, rotated_y + y, model[:, 2]])
    pixels, depth, d_pixel = project_rows(rows, points)
    sqrt_w = np.sqrt(rows.weights)[:, None]
    d_yaw = d_pixel[:, :, 1] * rotated_x[:, None] - d_pixel[:, :, 0] * rotated_y[:, None]
    jacobian = np.stack([d_pixel[:, :, 0], d_pixel[:, :, 1], d_yaw], axis=2) * sqrt_w[:, :, None]
    return (pixels - rows.pixels) * sqrt_w, jacobian, depth


def _weighted_errors(
    rows: ObservationRows, problem: np.ndarray, model: np.ndarray, params: np.ndarray
) -> np.ndarray:
    """(n,) sqrt(weight)·‖reprojection error‖ px; inf behind the camera."""
    residuals, _, depth = _residuals_and_jacobian(rows, problem, model, params)
    errors = np.linalg.norm(residuals, axis=1)
    return np.where((depth > 0) & np.isfinite(errors), errors, np.inf)


def _refine(
    rows: ObservationRows,
    problem: np.ndarray,
    model: np.ndarray,
    start: np.ndarray,
    rho: Loss,
    f_scale_px: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Levenberg–Marquardt on the robust cost from (P, 3) starts, all problems at once.

    A step solves (JᵀHJ + λ·diag JᵀHJ)·δ = −JᵀW·r per problem: W = ρ'(r²/f²) the IRLS weights
    (JᵀW·r is the exact gradient), H = max(ρ' + 2ρ''·r²/f², CURVATURE_FLOOR·ρ') (scipy's second-order
    correction, floored). Measured on 80 random problems: with H = W (plain IRLS) 14 evaluations
    on average (34 at most) against scipy's 9; scipy's bare correction (floored at ε) reached another
    local minimum once; floored at 0.1·ρ' 8 (22 at most), and the same optimum as scipy on 1000.
    A step is taken when that problem's robust cost drops; λ and convergence (scipy's xtol/ftol
    tests) are per problem, and converged problems leave the working set. Returns the (P, 3)
    optimum, (P,) bool converged within ``MAX_NFEV`` evaluations and (P,) nfev.
    """
    f2 = f_scale_px**2

    def evaluate(rows, problem, model, params):  # -> residuals (n, 2), Jacobian (n, 2, 3), costs (P,)
        residuals, jacobian, _ = _residuals_and_jacobian(rows, problem, model, params)
        cost = f2 * rho(residuals**2 / f2)[0]  # per component, as scipy applies the loss
        return residuals, jacobian, np.bincount(problem, weights=cost.sum(axis=1), minlength=len(params))

    params = np.array(start, dtype=float)
    nfev = np.ones(len(params), dtype=int)
    converged = np.zeros(len(params), dtype=bool)
    damping = np.full(len(params), 1e-3)
    residuals, jacobian, cost = evaluate(rows, problem, model, params)
    active = np.arange(len(params))  # the working set: problems (and their rows) still iterating
    stay = np.isfinite(cost)
    diagonal = np.arange(3)
    while True:
        if not stay.all():
            kept, problem = _rows_of(stay, problem)
            rows, model, residuals, jacobian = rows.take(kept), model[kept], residuals[kept], jacobian[kept]
            active, cost = active[stay], cost[stay]
        if len(active) == 0:
            return params, converged, nfev
        z = residuals**2 / f2
        _, slope, bend = rho(z)
        curvature = np.maximum(slope + 2 * bend * z, CURVATURE_FLOOR * slope)
        normal = np.einsum("nci,ncj->nij", jacobian * curvature[:, :, None], jacobian)
        normal = _per_problem(normal.reshape(-1, 9), problem, len(active)).reshape(-1, 3, 3)
        gradient = _per_problem(
            np.einsum("nci,nc->ni", jacobian * slope[:, :, None], residuals), problem, len(active)
        )
        normal[:, diagonal, diagonal] += damping[active, None] * np.maximum(
            normal[:, diagonal, diagonal], 1e-12
        )
        step = -np.linalg.solve(normal, gradient[:, :, None])[:, :, 0]
        trial = params[active] + step
        trial_residuals, trial_jacobian, trial_cost = evaluate(rows, problem, model, trial)
        nfev[active] += 1
        better = trial_cost < cost
        small_change = better & (cost - trial_cost <= FTOL * cost)
        small_step = np.linalg.norm(step, axis=1) <= XTOL * (XTOL + np.linalg.norm(params[active], axis=1))
        params[active[better]] = trial[better]
        moved = better[problem]
        residuals[moved], jacobian[moved] = trial_residuals[moved], trial_jacobian[moved]
        cost = np.where(better, trial_cost, cost)
        damping[active] = np.where(better, np.maximum(damping[active] / 10, 1e-9), damping[active] * 10)
        converged[active] = small_change | small_step
        stay = ~converged[active] & (nfev[active] < MAX_NFEV) & (damping[active] < 1e16)
