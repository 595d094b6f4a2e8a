"""Keypoints from several cameras → one deck pose per aircraft (shared by every keypoint pipeline).

1. Each camera's keypoint set is solved alone (the chosen solver), trying the wings-spread and the
   wings-folded model and keeping the one with more inliers, then the lower reprojection error.
2. One camera's poses of one aircraft (two boxes on it, or a box and a re-crop, of one aircraft
   type or two: sets within ``duplicate_fraction`` × the aircraft's length on the deck) are cut
   to the best (:func:`patriot.tracking.fusion.suppress_duplicates`, ranked like the wing
   models), then the single-camera poses are grouped across cameras on the deck plane
   (:func:`patriot.tracking.fusion.cluster_camera_poses`), across aircraft types too: the
   detector may call one aircraft an F/A-18 in one camera and an E-2 in another.
3. ``deck`` solver: one joint deck-constrained solve over all keypoints of a group, seeded with the
   group's fused pose and its cameras' majority wing model first, with the type of the track that
   seeded its sets (a one-camera group too, where its detector named another type), else every
   aircraft type where the pipeline follows the tracker (a group no track seeded is one no track
   is sure of: :func:`candidate_types`), else each type its cameras named. The type whose pose
   explains the keypoints best under the solver's own noise model wins (:func:`type_rank`: the
   likelihood, not the inlier count the wing models are chosen by). A track unsure of its type
   names its rival types (``type_candidates`` of its predicted pose,
   :meth:`patriot.tracking.tracker.DeckTracker.predictions`): they are all fitted, for a group of
   one camera too.
   ``pnp-svd``: the paper's per-camera poses fused by their covariances.
4. Each fused pose carries ``type_evidence`` (:class:`patriot.records.TypeEvidence`) for the
   tracker's type belief: its cameras' detected classes with their confidences (not those of sets
   cropped at a track's prediction, which carry the track's class), and each fitted type's
   residuals where several were fitted.
5. A group one camera saw and no track seeded (a new aircraft, on that camera's word alone) is
   ``unexplained`` (``TypeEvidence.unexplained``) where even the best type's pose does not explain
   its keypoints under the networks' keypoint noise (:func:`explains_keypoints`: a chi-square
   test of its inliers): a second box on an aircraft, a box on a shadow or on deck gear, whose
   keypoints every model fits at 10–25 px RMS where a right fit is at 2–3 px. The tracker starts and confirms no track from it (it may still keep one:
   ByteTrack's second pass). A group of two or more cameras is corroborated by their independent
   solves agreeing on the deck; one seeded by a track is that track's.

With the tracker's predicted poses (``priors``), a keypoint set that matches one is solved from it
(its wing model first) instead of from the closed-form seed with both wing models.

The deck solves of a step go to ``solve_deck`` in two batches, every keypoint set × both wing models
in step 1, every group × both wing models in step 3: by default the vectorised
:func:`patriot.geometry.deck_pose_batch.solve_deck_poses`; the scipy reference
:func:`~patriot.geometry.deck_pose_batch.solve_deck_poses_scipy` gives the same poses 2–4× slower
(``benchmarks/solver_batch.py``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from patriot.assets import WINGS, AircraftModel, aircraft_classes, asset_kind, load_aircraft
from patriot.choices import DEFAULT_SOLVER, SOLVERS, Solver
from patriot.data.rendered import FrameSet
from patriot.geometry.camera import Camera
from patriot.geometry.deck_pose_batch import (
    DeckPoseProblem,
    negative_log_likelihood,
    solve_deck_poses,
    weighted_residuals,
)
from patriot.geometry.fit_acceptance import KEYPOINT_SIGMA_PX, fit_acceptance, model_error_variance
from patriot.geometry.pnp_svd import solve_pnp_svd
from patriot.geometry.pose import KeypointObservation, PoseSolution
from patriot.pipelines.base import FrameEstimate
from patriot.pipelines.outline import OutlineRefiner
from patriot.pipelines.outline_stage import refine_estimate_poses
from patriot.pipelines.track_hints import TrackHint, match_hints, project_hints
from patriot.records import DeckPose, Keypoints, TypeEvidence, TypeFit
from patriot.tracking.fusion import cluster_camera_poses, fuse_cluster, suppress_duplicates
from patriot.tracking.keypoint_measurement import KeypointMeasurement

# One camera's two aircraft poses closer than this fraction of the (longer) aircraft's length are
# one aircraft seen twice (two detector boxes on it, a box and a hint crop, of one type or two:
# the detector's type is the less certain part). Parked aircraft stand at least about a folded
# wingspan apart (8.4 m for an F/A-18, which is 17.1 m long), while one aircraft's duplicates land
# a few metres apart at most (2–4 m: a part box's solve is off by about the part's offset).
DUPLICATE_FRACTION = 0.4

# The pixel σ given to keypoints no pose was solved from when the pipeline does not know its own
# (the oracle does: its noise): a network's keypoint at the 960×540 evaluation scale is found to a
# few pixels; the tracker's robust update bounds what a wrong one can pull.
UNSOLVED_SIGMA_PX = KEYPOINT_SIGMA_PX


def duplicate_radii(poses: list[DeckPose], fraction: float = DUPLICATE_FRACTION) -> dict[str, float]:
    """The duplicate radius (m) of each aircraft class among ``poses``: ``fraction`` × its length."""
    return {name: fraction * load_aircraft(name).length for name in {p.class_name for p in poses}}


DeckSolver = Callable[[list[DeckPoseProblem]], list[PoseSolution]]


@dataclass
class SolveGroup:
    """One solve: keypoint observations of one aircraft (one per camera), its model, an optional
    start (x m, y m, yaw rad; None: the closed-form seed) and the wing model to try first (None:
    both)."""

    observations: list[KeypointObservation]
    model: AircraftModel
    init: tuple[float, float, float] | None = None
    wings: str | None = None


@dataclass
class CameraSolution:
    keypoints: Keypoints
    solution: PoseSolution
    wings: str


def _observation(keypoints: Keypoints, camera: Camera) -> KeypointObservation:
    pixels = np.where(keypoints.confidence[:, None] > 0, keypoints.xy, np.nan)
    return KeypointObservation(camera=camera, pixels=pixels, weights=keypoints.confidence.copy())


def _score(solution: PoseSolution) -> tuple[int, float]:
    return (-solution.n_inliers, round(float(solution.rms_px), 6))


def _is_clean(solution: PoseSolution) -> bool:
    """Solved with every used keypoint an inlier."""
    return solution.success and solution.n_inliers == len(solution.residuals_px)


def _solve_wing_models(
    groups: list[SolveGroup], solver: Solver, solve_deck: DeckSolver
) -> list[tuple[PoseSolution, str] | None]:
    """Per group: the better wing model's (solution, wings), or None.

    pnp-svd solves one-camera groups alone; every other group × wing model is one batched deck solve.
    A group with a wing model to try first (a track's, or the cameras' majority in a joint solve)
    solves that one, and the other only where it failed or rejected a keypoint (the wrong wing
    model turns the wingtips into outliers): a wing change is still found, and a tracked aircraft
    costs one solve, not two.
    """
    solutions: list[dict[str, PoseSolution]] = [{} for _ in groups]

    def solve(jobs: list[tuple[int, str]]) -> None:
        deck: list[tuple[int, str, DeckPoseProblem]] = []
        for index, wings in jobs:
            group = groups[index]
            if solver == "pnp-svd" and len(group.observations) == 1:
                solutions[index][wings] = solve_pnp_svd(group.observations[0], group.model.points(wings))
            else:
                problem = DeckPoseProblem(group.observations, group.model.points(wings), group.init)
                deck.append((index, wings, problem))
        if deck:
            for (index, wings, _), solution in zip(deck, solve_deck([p for *_, p in deck]), strict=True):
                solutions[index][wings] = solution

    solve([(i, w) for i, group in enumerate(groups) for w in WINGS if group.wings in (None, w)])
    solve(
        [
            (i, w)
            for i, group in enumerate(groups)
            if group.wings is not None and not _is_clean(solutions[i][group.wings])
            for w in WINGS
            if w != group.wings
        ]
    )
    found: list[tuple[PoseSolution, str] | None] = []
    for group_solutions in solutions:
        best: tuple[PoseSolution, str] | None = None
        for wings in (w for w in WINGS if w in group_solutions):
            solution = group_solutions[wings]
            # More inliers first (the wrong wing model turns the wingtips into rejected outliers, with
            # a small RMS over what is left), then the lower RMS.
            if solution.success and (best is None or _score(solution) < _score(best[0])):
                best = (solution, wings)
        found.append(best)
    return found


def type_rank(group: SolveGroup, solution: PoseSolution, wings: str) -> tuple[float, tuple[int, float]]:
    """How a joint solve's candidate type ranks against the group's other types (lower is better):
    first the negative log-likelihood of the group's keypoints at its pose under the deck
    solver's own noise model (a Cauchy density of scale
    :data:`patriot.geometry.deck_pose.F_SCALE_PX` / √confidence for each pixel coordinate:
    :func:`patriot.geometry.deck_pose_batch.negative_log_likelihood`), then
    more inliers and the lower RMS (:func:`_score`) on a tie.

    Every type is fitted to the same keypoints (17 per camera for each model) with the same three
    unknowns, so the likelihoods compare as they are, with no term for model size. The inlier
    count alone does not: a rival's pose that keeps one more keypoint at a 48 px RMS is a worse
    explanation than the right type's at 6 px with that keypoint rejected."""
    problem = DeckPoseProblem(group.observations, group.model.points(wings), group.init)
    return negative_log_likelihood(problem, solution), _score(solution)


def seen_anew_by_one_camera(members: list[DeckPose]) -> bool:
    """Whether a group's camera poses are of one camera and no track seeded them: an aircraft only
    that camera's keypoints say is there (module doc, step 5)."""
    return len({m.camera for m in members}) == 1 and all(m.track_seed is None for m in members)


def explains_keypoints(group: SolveGroup, solution: PoseSolution, wings: str) -> bool:
    """Whether ``solution`` (``group`` solved with its ``wings`` model) explains the group's
    keypoints: the chi-square test of :func:`patriot.geometry.fit_acceptance.fit_acceptance` on
    its inliers' weighted residuals at the solved pose, under the pipelines' keypoint noise
    (:data:`patriot.geometry.fit_acceptance.KEYPOINT_SIGMA_PX` at the evaluation scale) at its
    false-alarm rate (:data:`patriot.geometry.fit_acceptance.FALSE_ALARM`)."""
    problem = DeckPoseProblem(group.observations, group.model.points(wings), group.init)
    residuals = weighted_residuals(problem, solution)
    if residuals is None:
        return False
    inliers = np.concatenate(
        [mask[o.used] for o, mask in zip(group.observations, solution.inlier_mask, strict=True)]
    )
    model_error = np.concatenate(
        [model_error_variance(o.pixels[o.used], o.weights[o.used]) for o in group.observations]
    )
    width = max(o.camera.width for o in group.observations)
    return fit_acceptance(residuals, inliers, width, model_error_px2=model_error).explained


def candidate_types(members: list[DeckPose], track_types: dict[str, tuple[str, ...]] | None) -> list[str]:
    """The aircraft types a group's joint solve tries: the types of the track its cameras' sets were
    seeded from (its class, or its rivals too where it is unsure: ``track_types`` maps a track id
    to them), when they name one track's (the detector's type is the less certain part), else
    every aircraft type; with no tracker to follow (``track_types`` None) and for a group that is
    not all aircraft, every type its cameras named.

    A group no track seeded is an aircraft no track is sure of: a new one, or one whose sets moved
    too far from its prediction to match it. Its type rests on the detector alone, which the type
    belief weighs at most ``TypeBeliefConfig.detector_log_odds`` (ln 2) a step: a fresh belief
    after one detection is under ``unsure_below`` (:class:`patriot.tracking.type_belief.TypeBelief`),
    so its rivals are fitted as an unsure track's are."""
    seeded = {
        tuple(track_types[m.track_seed])
        for m in members
        if track_types is not None and m.track_seed is not None and m.track_seed in track_types
    }
    if len(seeded) == 1:
        return sorted(next(iter(seeded)))
    named = {m.class_name for m in members}
    aircraft = aircraft_classes()
    return sorted(aircraft) if track_types is not None and named <= set(aircraft) else sorted(named)


def track_candidates(priors: list[DeckPose] | None) -> dict[str, tuple[str, ...]] | None:
    """Track id → the types to fit for it: its predicted pose's ``type_candidates``
    where it is unsure of its type, else its class; None without ``priors`` (a pipeline that does
    not follow the tracker; an empty list: a tracker with no tracks yet)."""
    if priors is None:
        return None
    return {prior.id: tuple(prior.type_candidates or (prior.class_name,)) for prior in priors}


def _offered_to_every_type(hints: dict[str, list[TrackHint]]) -> dict[str, list[TrackHint]]:
    """Each aircraft hint (projected with its track's type) also under every other aircraft type,
    so that a set the detector named another type still matches the track's prediction and is
    solved from it, with the track's type (and rivals) in the joint solve: the detector's type is
    the less certain part (:func:`match_hints` pairs sets and hints of one class)."""
    types = aircraft_classes()
    return {
        camera: [
            replace(hint, class_name=name) if name != hint.class_name else hint
            for hint in found
            for name in (types if hint.class_name in types else [hint.class_name])
        ]
        for camera, found in hints.items()
    }


def from_track_crop(keypoints: Keypoints) -> bool:
    """Whether a keypoint set was cropped where a track predicted its aircraft: the hrnet
    pipeline names such a set ``camera#index@track`` (its class is the track's, not a detector's)."""
    return "@" in (keypoints.asset_id or "")


def _type_fit(solution: PoseSolution, class_name: str, wings: str) -> TypeFit:
    residuals = tuple(float(r) for r in solution.residuals_px)
    pose = (float(solution.x), float(solution.y), math.degrees(solution.yaw))
    return TypeFit(class_name, wings, residuals, float(solution.rms_px), solution.n_inliers, pose)


def _to_pose(
    solution: PoseSolution,
    class_name: str,
    wings: str,
    confidence: float,
    type_evidence: TypeEvidence | None = None,
    camera: str | None = None,
    track_seed: str | None = None,
    cameras: tuple[str | None, ...] = (),
) -> DeckPose:
    """A solution as a pose: a camera's (``camera``, ``track_seed``) or a joint solve's (``cameras``)."""
    return DeckPose(
        id="",
        class_name=class_name,
        x=solution.x,
        y=solution.y,
        yaw_deg=math.degrees(solution.yaw),
        confidence=confidence,
        covariance=solution.covariance,
        type_evidence=type_evidence,
        wings=wings,
        rms_px=round(float(solution.rms_px), 3),
        camera=camera,
        track_seed=track_seed,
        cameras=cameras,
    )


def _start(hint: TrackHint | None) -> tuple[tuple[float, float, float] | None, str | None]:
    """A solve's (init, first wing model) from a matched hint's predicted pose, else (None, None)."""
    pose = None if hint is None else hint.pose
    if pose is None or pose.yaw_deg is None:
        return None, None
    wings = pose.wings
    return (pose.x, pose.y, math.radians(pose.yaw_deg)), wings if wings in WINGS else None


def solve_keypoint_sets(
    keypoint_sets: list[Keypoints],
    cameras: dict[str, Camera],
    solver: Solver = DEFAULT_SOLVER,
    gate_m: float = 3.0,
    solve_deck: DeckSolver = solve_deck_poses,
    duplicate_fraction: float = DUPLICATE_FRACTION,
    priors: list[DeckPose] | None = None,
    prior_agreement: float = 0.15,
) -> tuple[list[DeckPose], list[DeckPose]]:
    """(fused poses, per-camera poses) of :func:`solve_keypoint_sets_reporting_failures`."""
    fused, camera_poses, _ = solve_keypoint_sets_reporting_failures(
        keypoint_sets, cameras, solver, gate_m, solve_deck, duplicate_fraction, priors, prior_agreement
    )
    return fused, camera_poses


def solve_keypoint_sets_reporting_failures(
    keypoint_sets: list[Keypoints],
    cameras: dict[str, Camera],
    solver: Solver = DEFAULT_SOLVER,
    gate_m: float = 3.0,
    solve_deck: DeckSolver = solve_deck_poses,
    duplicate_fraction: float = DUPLICATE_FRACTION,
    priors: list[DeckPose] | None = None,
    prior_agreement: float = 0.15,
) -> tuple[list[DeckPose], list[DeckPose], list[Keypoints]]:
    """Per-camera keypoint sets → (fused poses, one per aircraft; per-camera poses, duplicates
    of one camera removed; the sets whose per-camera solve failed, in their order).

    keypoint_sets: each with ``xy`` (17, 2) px and ``confidence`` (17,) (0 = not found).
    solve_deck: solves a batch of :class:`DeckPoseProblem` (default :func:`solve_deck_poses`).
    priors: the tracker's predicted poses (with ``wings``): a set whose keypoints lie near
    a prior's projected model (:func:`patriot.pipelines.track_hints.match_hints`, within
    ``prior_agreement`` × its box diagonal) starts its solve at the prior with the prior's wing
    model first, instead of the closed-form RANSAC seed and both wing models: the cost that grows
    with the aircraft in view. Its camera pose gets ``track_seed`` (the track id).
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    singles: list[CameraSolution] = []
    camera_poses: list[DeckPose] = []
    hints: list[TrackHint | None] = [None] * len(keypoint_sets)
    if priors:
        seen = {name: cameras[name] for name in {k.camera for k in keypoint_sets}}
        hints = match_hints(
            keypoint_sets, _offered_to_every_type(project_hints(priors, seen)), prior_agreement
        )
    groups = [
        SolveGroup([_observation(k, cameras[k.camera])], load_aircraft(k.class_name), *_start(hint))
        for k, hint in zip(keypoint_sets, hints, strict=True)
    ]
    solved = _solve_wing_models(groups, solver, solve_deck)
    failed = [keypoints for keypoints, found in zip(keypoint_sets, solved, strict=True) if found is None]
    for keypoints, hint, found in zip(keypoint_sets, hints, solved, strict=True):
        if found is None:
            continue
        solution, wings = found
        singles.append(CameraSolution(keypoints, solution, wings))
        confidence = float(np.mean(keypoints.confidence[keypoints.confidence > 0]))
        seed = None if hint is None else hint.track_id
        camera_poses.append(
            _to_pose(
                solution, keypoints.class_name, wings, confidence, camera=keypoints.camera, track_seed=seed
            )
        )
    radii = duplicate_radii(camera_poses, duplicate_fraction)
    ranks = [_score(s.solution) for s in singles]
    kept = suppress_duplicates(camera_poses, radii, rank=ranks, kind=asset_kind)
    singles, camera_poses = [singles[i] for i in kept], [camera_poses[i] for i in kept]
    track_types = track_candidates(priors)
    fused: list[DeckPose] = []
    votes: list[tuple[tuple[str, float], ...]] = []  # per fused pose: its detectors' (class, confidence)
    joint = []  # (index into fused, members, aircraft type, SolveGroup) of each joint solve
    for cluster in cluster_camera_poses(camera_poses, gate_m=gate_m, kind=asset_kind):
        members = [camera_poses[i] for i in cluster]
        combined = fuse_cluster(members)
        wings = [str(m.wings) for m in members]
        combined.wings = max(set(wings), key=wings.count)
        detected = [i for i in cluster if not from_track_crop(singles[i].keypoints)]
        votes.append(tuple((camera_poses[i].class_name, float(camera_poses[i].confidence)) for i in detected))
        types = candidate_types(members, track_types)
        # One camera's pose stands only where it was solved as the one type to try: a set the
        # detector named otherwise (an E-2 for a track sure it is an F/A-18) was solved with the
        # wrong model, metres off along the aircraft, and is solved again as the track's type.
        if solver == "deck" and (len(cluster) > 1 or types != [members[0].class_name]):
            observations = [
                _observation(singles[i].keypoints, cameras[singles[i].keypoints.camera]) for i in cluster
            ]
            init = (combined.x, combined.y, math.radians(combined.yaw_deg or 0.0))
            for class_name in types:
                group = SolveGroup(observations, load_aircraft(class_name), init, combined.wings)
                joint.append((len(fused), members, class_name, group))
        fused.append(combined)
    found_joint = _solve_wing_models([group for *_, group in joint], solver, solve_deck)
    best: dict[int, tuple[PoseSolution, str, str, list[DeckPose], SolveGroup]] = {}
    best_rank: dict[int, tuple[float, tuple[int, float]]] = {}
    fits: dict[int, list[TypeFit]] = {}
    for (index, members, class_name, group), found in zip(joint, found_joint, strict=True):
        if found is None:
            continue
        solution, wings = found
        fits.setdefault(index, []).append(_type_fit(solution, class_name, wings))
        rank = type_rank(group, solution, wings)
        if index not in best or rank < best_rank[index]:
            best[index], best_rank[index] = (solution, wings, class_name, members, group), rank
    for index, pose in enumerate(fused):
        compared = fits.get(index, [])
        evidence = TypeEvidence(votes=votes[index], fits=tuple(compared) if len(compared) > 1 else ())
        if index in best:
            solution, wings, class_name, members, group = best[index]
            if seen_anew_by_one_camera(members):
                evidence = replace(evidence, unexplained=not explains_keypoints(group, solution, wings))
            cameras_used = tuple(m.camera for m in members)
            fused[index] = _to_pose(
                solution, class_name, wings, pose.confidence, evidence, cameras=cameras_used
            )
        else:
            pose.type_evidence = evidence
    return fused, camera_poses, failed


def estimate_from_keypoints(
    frame_set: FrameSet,
    cameras: dict[str, Camera],
    keypoint_sets: list[Keypoints],
    solver: Solver,
    stage_seconds: dict[str, float],
    priors: list[DeckPose] | None = None,
    images: dict[str, np.ndarray] | None = None,
    outline: OutlineRefiner | None = None,
    unsolved: list[Keypoints] | None = None,
    keypoint_sigma_px: float = UNSOLVED_SIGMA_PX,
) -> FrameEstimate:
    """A keypoint pipeline's time step: solve the keypoint sets (seeded from the tracker's
    predicted ``priors`` where they match), refine the fused poses against the ``images`` with
    ``outline`` when given (:mod:`patriot.pipelines.outline`), time it, and wrap it all up.

    ``unsolved``: aircraft keypoint sets the pipeline found too few keypoints in to solve; they and
    the sets whose solve failed become the estimate's ``unsolved`` measurements (pixel σ
    ``keypoint_sigma_px``), for the tracker to update its tracks with."""
    start = time.perf_counter()
    poses, camera_poses, failed = solve_keypoint_sets_reporting_failures(
        keypoint_sets, cameras, solver, priors=priors
    )
    stage_seconds["solver+fusion"] = time.perf_counter() - start
    measurements = [
        KeypointMeasurement.from_keypoints(k, cameras[k.camera], keypoint_sigma_px)
        for k in [*(unsolved or []), *failed]
    ]
    stage_counts: dict[str, int] = {}
    poses = refine_estimate_poses(outline, poses, images, cameras, stage_seconds, priors, stage_counts)
    return FrameEstimate(
        frame=frame_set.frame,
        t=frame_set.t,
        poses=poses,
        camera_poses=camera_poses,
        keypoints=keypoint_sets,
        unsolved=[m for m in measurements if m is not None],
        stage_seconds=stage_seconds,
        stage_counts=stage_counts,
    )
