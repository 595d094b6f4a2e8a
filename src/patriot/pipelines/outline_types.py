"""The outline as type evidence: where a track is unsure of its aircraft's type, every candidate
type's mesh outline is fitted to the time step's images and how well each fits is handed to the
tracker's type belief (:class:`patriot.records.OutlineTypeFit` in the pose's
:class:`patriot.records.TypeEvidence`; weighed in :mod:`patriot.tracking.type_belief`).

The types compared for an aircraft: its pose's type, the types the keypoint solver fitted to it
(``TypeEvidence.fits``) and the ``type_candidates`` of the tracker's prediction it matches
(:meth:`patriot.tracking.tracker.DeckTracker.predictions`), and every type where the refinement
found its own type's outline of the wrong shape (``outline = "mismatch"``, with
``compare_mismatched``); with fewer than two, nothing is fitted.
Every type is fitted (:func:`patriot.geometry.outline.fit_outline`) from the refined pose (the
solver's where the refinement kept none) and, where the solver fitted that type, from its own
keypoint solve too (the better fit counts), in the same cameras, with the nearer
aircraft's silhouettes blocked as in the refinement, and scored by
:func:`outline_log_likelihoods` (the score in :mod:`patriot.pipelines.outline_types_config`). A fit
that moves farther than the refinement trusts (``max_shift_m``, ``max_turn_deg``) locked onto
something else: all its points count as outliers; where the best-scoring type's fit does not
pass the refinement's support gates, the comparison says nothing. The pose itself is left as the refinement gave
it: the comparison is evidence about the type, never a pose.

The fits come out of the step's outline budget: what the refinement's searches left of
``max_fits_per_step`` and of ``budget_s``; an aircraft whose comparison does not fit in what is
left is not compared (its evidence is the keypoints' and the detector's alone).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from patriot.assets import WINGS, aircraft_classes
from patriot.geometry.camera import Camera, project_points
from patriot.geometry.outline import EdgeGradients, OutlineFit, OutlineView, edge_gradients, fit_outline
from patriot.geometry.pose import planar_pose_to_deck
from patriot.pipelines.outline import OutlineRefiner, OutlineResult
from patriot.pipelines.outline_types_config import OutlineTypesConfig
from patriot.records import DeckPose, OutlineTypeFit, TypeEvidence, wrap_rad


@dataclass(frozen=True)
class OutlineScore:
    """One type's outline fit reduced to its score: ``searched`` outline points (all cameras),
    ``costs`` (per point that found an edge, ``min(r² / σ², outlier_sigmas²)``), ``inliers``
    (points within 1 px), ``median_px`` (median |r| over the points that found an edge; inf:
    none did) and ``supported``: whether the fit passed the refinement's support gates
    (:meth:`patriot.pipelines.outline.OutlineRefiner.supported`) within its moves."""

    class_name: str
    wings: str
    searched: int
    costs: np.ndarray
    inliers: int
    median_px: float
    supported: bool = True

    def mean_cost(self, outlier_cost: float) -> float:
        """Mean cost per searched point, a point without an edge at ``outlier_cost``."""
        if self.searched <= 0:
            return outlier_cost
        unmatched = max(0, self.searched - len(self.costs))
        return (float(np.sum(self.costs)) + unmatched * outlier_cost) / self.searched


def fit_residuals_px(fit: OutlineFit) -> np.ndarray:
    """Signed point-to-edge distances (px) of every matched outline point at the fit's pose."""
    pose = (fit.x, fit.y, fit.yaw)
    out = [
        np.sum(
            (project_points(m.camera, planar_pose_to_deck(m.points_model, *pose))[0] - m.targets) * m.normals,
            1,
        )
        for m in fit.matches
    ]
    return np.concatenate(out) if out else np.zeros(0)


def score_fit(
    class_name: str,
    wings: str,
    fit: OutlineFit | None,
    start: tuple[float, float, float],
    config: OutlineTypesConfig,
    max_shift_m: float,
    max_turn_deg: float,
    supported: bool = True,
) -> OutlineScore:
    """``fit`` (from ``start``: x m, y m, yaw rad; ``supported``: it passed the support gates) as an
    :class:`OutlineScore`; no fit, or one that moved beyond ``max_shift_m`` / ``max_turn_deg``,
    scores every point as an outlier, unsupported."""
    if fit is None:
        return OutlineScore(class_name, wings, 0, np.zeros(0), 0, math.inf, False)
    searched = sum(m.searched for m in fit.matches)
    turn = math.degrees(abs(wrap_rad(fit.yaw - start[2])))
    if math.hypot(fit.x - start[0], fit.y - start[1]) > max_shift_m or turn > max_turn_deg:
        return OutlineScore(class_name, wings, searched, np.zeros(0), 0, math.inf, False)
    residuals = fit_residuals_px(fit)
    costs = np.minimum((residuals / config.sigma_px) ** 2, config.outlier_sigmas**2)
    median = float(np.median(np.abs(residuals))) if len(residuals) else math.inf
    inliers = int(np.sum(np.abs(residuals) <= 1.0))
    return OutlineScore(class_name, wings, searched, costs, inliers, median, supported)


def outline_log_likelihoods(scores: list[OutlineScore], config: OutlineTypesConfig) -> list[OutlineTypeFit]:
    """Each scored type's log-likelihood relative to the best (nats, in ``[−max_log_odds, 0]``;
    the formula in :mod:`patriot.pipelines.outline_types_config`). A type scored twice (both wing
    models) keeps its better score. Empty when fewer than two types have outline points, or when
    the best-scoring type's fit is not ``supported``: from a start too far off for any type's
    outline to settle, a part of one type's outline locked onto some edges beats the others'
    failed fits without telling the type."""
    outlier = config.outlier_sigmas**2
    best_of: dict[str, tuple[float, OutlineScore]] = {}
    for score in scores:
        cost = score.mean_cost(outlier)
        if score.class_name not in best_of or cost < best_of[score.class_name][0]:
            best_of[score.class_name] = (cost, score)
    searched = [score.searched for _, score in best_of.values() if score.searched > 0]
    if len(best_of) < 2 or not searched:
        return []
    independent = min(searched) / config.points_per_independent
    lowest, best = min(best_of.values(), key=lambda item: item[0])
    if not best.supported:
        return []
    return [
        OutlineTypeFit(
            class_name=name,
            wings=score.wings,
            searched=score.searched,
            inliers=score.inliers,
            median_px=round(score.median_px, 3) if math.isfinite(score.median_px) else math.inf,
            log_likelihood=max(-config.max_log_odds, -0.5 * config.weight * independent * (cost - lowest))
            + 0.0,
        )
        for name, (cost, score) in best_of.items()
    ]


def compared_types(pose: DeckPose, prior: DeckPose | None, mismatched: bool = False) -> list[str]:
    """The aircraft types to compare for ``pose`` (module doc), its own first; every type where
    its own outline was ``mismatched``; empty when fewer than two."""
    names = [pose.class_name, *(aircraft_classes() if mismatched else [])]
    if pose.type_evidence is not None:
        names += [fit.class_name for fit in pose.type_evidence.fits]
    if prior is not None and prior.type_candidates:
        names += list(prior.type_candidates)
    aircraft = set(aircraft_classes())
    unique = [name for i, name in enumerate(names) if name in aircraft and name not in names[:i]]
    return unique if len(unique) > 1 else []


def _starts(pose: DeckPose, refined: DeckPose, class_name: str) -> list[tuple[float, float, float]]:
    """Where ``class_name``'s outline fit starts (x m, y m, yaw rad): the refined pose (the fused
    one where the refinement left no heading) and, where the solver fitted that type to the
    keypoints, its own solved pose too (a rival's reference point and heading can sit apart from
    the winning type's solve); the better of the fits counts (:func:`outline_log_likelihoods`)."""
    at = refined if refined.yaw_deg is not None else pose
    starts = [(at.x, at.y, math.radians(at.yaw_deg or 0.0))]
    fits = pose.type_evidence.fits if pose.type_evidence is not None else ()
    for fit in fits:
        if fit.class_name == class_name and fit.pose is not None:
            x, y, yaw_deg = fit.pose
            own = (x, y, math.radians(yaw_deg))
            moved = math.hypot(x - starts[0][0], y - starts[0][1])
            turned = math.degrees(abs(wrap_rad(own[2] - starts[0][2])))
            if moved > 0.05 or turned > 0.2:  # farther than one fit's own convergence
                starts.append(own)
            break
    return starts


def _with_outline_fits(pose: DeckPose, fits: list[OutlineTypeFit]) -> DeckPose:
    evidence = pose.type_evidence or TypeEvidence(votes=((pose.class_name, float(pose.confidence)),))
    return replace(pose, type_evidence=replace(evidence, outline_fits=tuple(fits)))


def compare_outline_types(
    refiner: OutlineRefiner,
    fused: list[DeckPose],
    result: OutlineResult,
    images: dict[str, np.ndarray],
    cameras: dict[str, Camera],
    priors: list[DeckPose] | None = None,
) -> tuple[list[DeckPose], int]:
    """The refined poses of ``result`` (of the ``fused`` poses), each unsure aircraft's with its
    types' :class:`OutlineTypeFit` in its ``type_evidence`` (module doc), and the fits run; the
    poses unchanged when the comparison is off (``OutlineConfig.types.enabled``)."""
    cfg = refiner.config
    types_cfg = cfg.types
    if not types_cfg.enabled:
        return result.poses, 0
    started = time.perf_counter()
    fits_left = None if cfg.max_fits_per_step is None else cfg.max_fits_per_step - result.work.fits
    deadline = None if cfg.budget_s is None else started + cfg.budget_s - result.work.seconds
    priors = priors or []
    track_of = [refiner.nearest_prior_index(p, priors, cfg.duplicate_prior_m) for p in fused]
    gradients: dict[str, EdgeGradients] = {}
    silhouettes: dict[tuple[str, int], np.ndarray] = {}
    out = list(result.poses)
    runs = 0
    for index, (pose, refined) in enumerate(zip(fused, result.poses, strict=True)):
        if pose.class_name not in refiner.aircraft or pose.yaw_deg is None:
            continue
        if refiner.answers_to_nothing(pose, track_of[index]):  # no track to take the evidence
            continue
        mismatched = types_cfg.compare_mismatched and refined.outline == "mismatch"
        names = compared_types(pose, refiner.nearest_prior(pose, priors), mismatched)
        views_of = refiner.views_of(pose, images, cameras)
        wings = [str(refined.wings)] if refined.wings in WINGS else list(WINGS)
        needed = sum(len(_starts(pose, refined, name)) for name in names) * len(wings)
        if not names or not views_of:
            continue
        if (fits_left is not None and needed > fits_left) or (
            deadline is not None and time.perf_counter() >= deadline
        ):
            continue
        for name in views_of:
            if name not in gradients:
                gradients[name] = edge_gradients(images[name])
        others = [
            i
            for i, p in enumerate(fused)
            if i != index
            and p.class_name in refiner.aircraft
            and (track_of[i] is None or track_of[i] != track_of[index])
        ]
        views = [
            OutlineView(
                cameras[name],
                gradients[name],
                refiner.blocked(cameras[name], pose, fused, others, images[name].shape[:2], silhouettes),
            )
            for name in views_of
        ]
        scores = []
        for class_name in names:
            for start in _starts(pose, refined, class_name):
                for wing in wings:
                    model = refiner.models(replace(pose, class_name=class_name), wing)
                    fit = fit_outline(model, start, views, search_px=cfg.search_px, min_edge=cfg.min_edge)
                    supported = fit is not None and refiner.supported(fit)
                    scores.append(
                        score_fit(
                            class_name,
                            wing,
                            fit,
                            start,
                            types_cfg,
                            cfg.max_shift_m,
                            cfg.max_turn_deg,
                            supported,
                        )
                    )
        runs += needed
        if fits_left is not None:
            fits_left -= needed
        compared = outline_log_likelihoods(scores, types_cfg)
        if compared:
            out[index] = _with_outline_fits(refined, compared)
    return out, runs
