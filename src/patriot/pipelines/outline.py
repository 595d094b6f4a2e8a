"""Outline refinement: each fused aircraft pose of a time step, moved until the aircraft's outline
meets the image edges in every camera that sees it (:mod:`patriot.geometry.outline`); the settings,
and what each threshold means, in :mod:`patriot.pipelines.outline_config`.

The keypoint solve gets the pose to about a degree; the outline, hundreds of pixels long, to a few
tenths. The model is the type's mesh (:mod:`patriot.synth.meshes`) with the solver's wing state,
unless the refiner is given each aircraft's own (``models``). A nearer aircraft's silhouette is
blocked for the search, unless it is a second estimate of the same aircraft. Where the fit from
the pose is not trusted, the search tries the other wing state, the tracker's prediction, small
turns, for a new aircraft slides along its cameras' ray, then a heading sweep
(:meth:`OutlineRefiner._searching`); a fit far from the prediction must be well supported to
overrule it, and one whose median residual tells a wrong shape is not kept (``outline`` =
"mismatch"). A trusted fit is fitted again with the model's length and span scales free (a real
airframe is a few percent off its type's model) and that fit kept where its scales depart from
1 by as much as a real airframe does (:meth:`OutlineRefiner._with_scales`; the config's module
doc, Shape): the pose then carries ``outline_scales`` and a covariance marginal over them. If
nothing is trusted, the solver's pose stands. A pose that could serve no track is not searched
(:meth:`OutlineRefiner.answers_to_nothing`: keypoints no type explains, no track near): its box
holds no aircraft outline, and every start of the new-aircraft search would fail on it, each time
step its box returns. A kept fit is combined with the keypoint pose by their information (:meth:`OutlineRefiner._weighed`,
:mod:`patriot.pipelines.outline_trust`): where the outline pins the pose far tighter than the
keypoints (an aircraft seen large, in several cameras) the pose is the fit's; where it does not (one
far camera) the pose lies between the two. A kept pose carries ``outline_px`` (RMS point-to-edge
distance), ``outline_share`` (the fit's weight in its yaw) and the combined covariance (the fit's
times ``covariance_inflation`` where it stands alone).

A time step's aircraft are searched side by side on ``workers`` threads, each against the fused
poses as given (never another's refined pose), so the poses do not depend on the workers. A step
runs at most ``max_fits_per_step`` fits and starts no search stage after ``budget_s`` wall
seconds: the stages run in turn over all aircraft (:mod:`patriot.pipelines.outline_budget`), so
the slides and sweeps, tens of fits each, are what a crowded deck loses first, and within a stage
the aircraft go in :meth:`OutlineRefiner._priority` order. A search the budget stops keeps what
its fits so far settle on, and the solver's pose where none ran, with ``outline`` = "cut" or
"unrefined".
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache

import cv2
import numpy as np

from patriot.assets import WINGS, aircraft_classes
from patriot.geometry.camera import Camera, project_points
from patriot.geometry.outline import (
    EdgeGradients,
    OutlineFit,
    OutlineModel,
    OutlineView,
    edge_gradients,
    fit_outline,
    mesh_edge_points,
    silhouette_mask,
)
from patriot.geometry.pose import planar_pose_to_deck
from patriot.pipelines.outline_budget import OutlineWork, Search, Stage, StepBudget, run_searches
from patriot.pipelines.outline_config import OutlineConfig
from patriot.pipelines.outline_scale_memory import ScaleKey, ScaleMemory
from patriot.pipelines.outline_search_memory import SearchKey, SearchMemory, SearchOutcome
from patriot.pipelines.outline_trust import fuse_outline_with_keypoints
from patriot.records import DeckPose, wrap_deg, wrap_rad


@dataclass(frozen=True)
class OutlineResult:
    """A time step's refined poses (in the order given) and what refining them took."""

    poses: list[DeckPose]
    work: OutlineWork


@lru_cache(maxsize=16)
def outline_model(class_name: str, wings: str) -> OutlineModel:
    """The outline model of an aircraft type with its wings ``spread`` or ``folded``."""
    from patriot.synth.meshes import asset_mesh

    triangles = asset_mesh(class_name, wings).positions.astype(float).reshape(-1, 3, 3)
    return OutlineModel(triangles, mesh_edge_points(triangles))


def _pose_tuple(pose: DeckPose) -> tuple[float, float, float]:
    return (pose.x, pose.y, math.radians(pose.yaw_deg or 0.0))


def _moved_to(pose: DeckPose, prior: DeckPose) -> DeckPose:
    """``pose`` (its class, wings, extras) at the prior's position and heading: a fit's start."""
    return replace(pose, x=prior.x, y=prior.y, yaw_deg=prior.yaw_deg)


def _sees(camera: Camera, pose: DeckPose) -> bool:
    pixel, depth = project_points(camera, np.array([[pose.x, pose.y, 1.0]]))
    return bool(depth[0] > 0 and 0 <= pixel[0, 0] < camera.width and 0 <= pixel[0, 1] < camera.height)


# The outline model to fit for a pose with a wing state: by default its type's nominal mesh.
ModelSource = Callable[[DeckPose, str], OutlineModel]


def nominal_model(pose: DeckPose, wings: str) -> OutlineModel:
    """The nominal mesh of the pose's aircraft type (:func:`outline_model`)."""
    return outline_model(pose.class_name, wings)


class OutlineRefiner:
    """Refines a time step's fused aircraft poses against its camera images (module doc).

    ``models`` gives the outline model of a pose (default: its type's nominal mesh); a caller that
    knows an aircraft's own shape (a measured airframe, the renderer's perturbed mesh) passes it.
    """

    def __init__(self, config: OutlineConfig | None = None, models: ModelSource | None = None):
        self.config = config or OutlineConfig()
        self.models = models or nominal_model
        self.aircraft = set(aircraft_classes())
        self.scale_memory = ScaleMemory(self.config.scale_confirmations, self.config.scale_skip_steps)
        self.search_memory = SearchMemory(
            self.config.search_hold_steps, self.config.search_hold_m, self.config.search_hold_deg
        )

    def __call__(
        self,
        poses: list[DeckPose],
        images: dict[str, np.ndarray],
        cameras: dict[str, Camera],
        priors: list[DeckPose] | None = None,
    ) -> list[DeckPose]:
        """The poses of :meth:`refine`."""
        return self.refine(poses, images, cameras, priors).poses

    def refine(
        self,
        poses: list[DeckPose],
        images: dict[str, np.ndarray],
        cameras: dict[str, Camera],
        priors: list[DeckPose] | None = None,
    ) -> OutlineResult:
        """poses: fused poses (aircraft have ``wings``); images: BGR uint8 per camera;
        priors: the tracker's predicted poses. Returns the poses, in their order, with each
        aircraft's refined where the fit is trusted (:meth:`_refine_from_starts`), and what it took;
        a pose that answers to nothing (:meth:`answers_to_nothing`) is left as given.
        The aircraft are searched side by side on ``workers`` threads, stage by stage, within the
        step's budget, in the order of :meth:`_priority` (:mod:`patriot.pipelines.outline_budget`);
        every search sees the fused poses as given (its occluders, its duplicates), none another's
        result, so the order and the workers do not change any pose."""
        start = time.perf_counter()
        cfg = self.config
        priors = priors or []
        gradients: dict[str, EdgeGradients] = {}
        silhouettes: dict[tuple[str, int], np.ndarray] = {}  # each aircraft drawn once per camera
        track_of = [self.nearest_prior_index(p, priors, cfg.duplicate_prior_m) for p in poses]
        self.scale_memory.begin_step(priors)
        self.search_memory.begin_step(priors)
        queued: list[tuple[tuple[int, float], int, Search]] = []
        scale_keys: dict[int, tuple[ScaleKey | None, bool]] = {}
        searched: dict[int, tuple[SearchKey | None, bool, SearchOutcome, DeckPose | None]] = {}
        work = OutlineWork()
        for index, pose in enumerate(poses):
            if pose.class_name not in self.aircraft or pose.yaw_deg is None:
                continue
            if self.answers_to_nothing(pose, track_of[index]):
                work.unexplained += 1
                continue
            names = self.views_of(pose, images, cameras)
            if not names:  # nothing to fit it to
                continue
            for name in names:
                if name not in gradients:
                    gradients[name] = edge_gradients(images[name])

            def views(index: int = index, names: list[str] = names) -> list[OutlineView]:
                others = [
                    i
                    for i, p in enumerate(poses)
                    if i != index
                    and p.class_name in self.aircraft
                    and (track_of[i] is None or track_of[i] != track_of[index])
                ]
                return [
                    OutlineView(
                        cameras[name],
                        gradients[name],
                        self.blocked(
                            cameras[name], poses[index], poses, others, images[name].shape[:2], silhouettes
                        ),
                    )
                    for name in names
                ]

            prior = self.nearest_prior(pose, priors)
            beside_track = prior is None and track_of[index] is not None
            key = ScaleMemory.key(pose, prior)
            scales = self.scale_memory.fits_scales(key)
            scale_keys[index] = (key, scales)
            search_key = SearchMemory.key(pose, prior)
            wide = self.search_memory.searches_wide(search_key, pose, prior)
            if not wide:
                work.held += 1
            outcome = SearchOutcome()
            searched[index] = (search_key, wide, outcome, prior)
            search = self._searching(
                pose, views, prior, beside_track=beside_track, scales=scales, wide=wide, outcome=outcome
            )
            queued.append((self._priority(pose, prior, beside_track), index, search))
        queued.sort(key=lambda item: (item[0], item[1]))
        budget = StepBudget(cfg.max_fits_per_step, cfg.budget_s, start)
        settled = run_searches([search for _, _, search in queued], budget, cfg.workers, work)
        out = list(poses)
        for (_, index, _), pose in zip(queued, settled, strict=True):
            out[index] = self._weighed(poses[index], pose)
            self.scale_memory.record(*scale_keys[index], pose)
            search_key, wide, outcome, prior = searched[index]
            self.search_memory.record(search_key, wide, outcome, poses[index], prior)
        work.seconds = time.perf_counter() - start
        return OutlineResult(out, work)

    @staticmethod
    def answers_to_nothing(pose: DeckPose, track_index: int | None) -> bool:
        """Whether a pose's outline could serve no track: the solver found its keypoints explained
        by no aircraft type (``TypeEvidence.unexplained``: one camera's box on deck markings, a
        shadow, deck gear), so the tracker starts no track from it, and no track's prediction lies
        within ``duplicate_prior_m`` (``track_index``: :meth:`nearest_prior_index` there, None), as
        far as the tracker's association gate reaches (``TrackerConfig.max_gate_m``, 12 m), so it
        keeps none either. Its search would run every start of a new aircraft's (40 fits) and
        find nothing, each time step the box comes back."""
        evidence = pose.type_evidence
        return track_index is None and evidence is not None and evidence.unexplained

    def _weighed(self, given: DeckPose, settled: DeckPose) -> DeckPose:
        """The pose a search settled on, combined with the keypoint pose ``given`` by their
        information where it is an outline fit (:mod:`patriot.pipelines.outline_trust`): the
        keypoint covariance times ``keypoint_covariance_inflation``, the fit's as handed to the
        tracker. The fit stands alone where the option is off, either covariance is unusable or
        the two disagree beyond ``fusion_max_chi2``; ``outline_share`` says how much of the fit's
        yaw the pose took (1: all of it)."""
        inflation = self.config.keypoint_covariance_inflation
        if (
            inflation is None
            or settled.outline_px is None
            or settled.yaw_deg is None
            or given.yaw_deg is None
            or given.covariance is None
        ):
            return settled
        fused = fuse_outline_with_keypoints(
            _pose_tuple(given),
            np.asarray(given.covariance, float) * inflation,
            _pose_tuple(settled),
            settled.covariance,
            self.config.fusion_max_chi2,
        )
        if fused is None:
            return replace(settled, outline_share=1.0)
        return replace(
            settled,
            x=fused.x,
            y=fused.y,
            yaw_deg=math.degrees(fused.yaw),
            covariance=fused.covariance,
            outline_share=round(fused.outline_share, 3),
        )

    def _priority(self, pose: DeckPose, prior: DeckPose | None, beside_track: bool) -> tuple[int, float]:
        """The order in which the step's aircraft are searched, smallest first (:meth:`refine`): a
        new aircraft first (no prediction: the outline is all it has, and its first poses start
        its track), then the tracked ones by how far the solver's pose is from their prediction
        (the larger of the distance over ``prior_agreement_m`` and the turn over
        ``prior_agreement_deg``: a pose that agrees with its prediction gains least from the
        outline, the tracker has it already), then the second estimates of a tracked aircraft
        (``duplicate_prior_m``), whose track has its own estimate."""
        if beside_track:
            return (2, 0.0)
        if prior is None:
            return (0, 0.0)
        cfg = self.config
        turn = abs(wrap_deg((pose.yaw_deg or 0.0) - (prior.yaw_deg or 0.0)))
        distance = math.hypot(pose.x - prior.x, pose.y - prior.y)
        return (1, -max(distance / cfg.prior_agreement_m, turn / cfg.prior_agreement_deg))

    @staticmethod
    def views_of(pose: DeckPose, images: dict[str, np.ndarray], cameras: dict[str, Camera]) -> list[str]:
        """The cameras with an image in which the pose's reference point, 1 m up, is in view."""
        return [name for name, camera in cameras.items() if name in images and _sees(camera, pose)]

    def nearest_prior(self, pose: DeckPose, priors: list[DeckPose]) -> DeckPose | None:
        index = self.nearest_prior_index(pose, priors, self.config.prior_gate_m)
        return None if index is None else priors[index]

    def nearest_prior_index(self, pose: DeckPose, priors: list[DeckPose], within_m: float) -> int | None:
        """The index of the aircraft prediction (with a heading) nearest ``pose`` within ``within_m``."""
        near = [
            (math.hypot(p.x - pose.x, p.y - pose.y), i)
            for i, p in enumerate(priors)
            if p.class_name in self.aircraft and p.yaw_deg is not None
        ]
        near = [(d, i) for d, i in near if d <= within_m]
        return min(near)[1] if near else None

    def blocked(
        self,
        camera: Camera,
        pose: DeckPose,
        poses: list[DeckPose],
        others: list[int],
        shape: tuple[int, int],
        silhouettes: dict[tuple[str, int], np.ndarray],
    ) -> np.ndarray | None:
        """(H, W) bool: pixels of the aircraft ``poses[others]`` nearer to ``camera`` than
        ``pose``, grown by the margin. ``silhouettes`` caches each one's mask per camera."""
        distance = np.linalg.norm(camera.center[:2] - [pose.x, pose.y])
        nearer = [
            i for i in others if np.linalg.norm(camera.center[:2] - [poses[i].x, poses[i].y]) < distance
        ]
        if not nearer:
            return None
        mask = np.zeros(shape, np.uint8)
        for i in nearer:
            if (camera.name, i) not in silhouettes:
                other = poses[i]
                model = self.models(other, other.wings or "spread")
                triangles = planar_pose_to_deck(model.triangles.reshape(-1, 3), *_pose_tuple(other))
                silhouettes[(camera.name, i)] = silhouette_mask(triangles, camera, shape)
            mask |= silhouettes[(camera.name, i)]
        size = 2 * self.config.occluder_margin_px + 1
        return cv2.dilate(mask, np.ones((size, size), np.uint8)) > 0

    def _refine_from_starts(
        self,
        pose: DeckPose,
        views: list[OutlineView],
        prior: DeckPose | None,
        *,
        beside_track: bool = False,
        scales: bool = True,
    ) -> DeckPose:
        """:meth:`_searching` run to its end, every stage granted."""
        search = self._searching(pose, lambda: views, prior, beside_track=beside_track, scales=scales)
        try:
            next(search)
            while True:
                search.send(True)
        except StopIteration as stop:
            return stop.value

    def _searching(
        self,
        pose: DeckPose,
        views: Callable[[], list[OutlineView]],
        prior: DeckPose | None,
        *,
        beside_track: bool = False,
        scales: bool = True,
        wide: bool = True,
        outcome: SearchOutcome | None = None,
    ) -> Search:
        """The search for ``pose``'s outline, stage by stage (:class:`Stage`: each yielded before
        it runs, sent True to run it; ``views`` are made when the first one runs). The first
        trusted fit from: the pose (with the other wing state where the solver's
        does not fit), or its prior where that fit is missing or
        disagrees with the prior (then the one of the two with more edge points within 1 px); the
        pose turned by each of ``retry_turns_deg``; with no prior, the pose slid along its
        cameras' ray (:meth:`_along_ray`) and turned by 0 and each retry turn; then the prior (or
        the pose) by each of ``sweep_turns_deg`` (the start with the most edge points within
        1 px: a turned start may settle on the wrong outline, the right one holds more edges).
        ``beside_track`` (a second estimate of a tracked aircraft): no slide and no sweep. A fit that
        disagrees with the prior counts only with ``min_inliers_to_overrule`` edge points within
        1 px; where all fits found fall short of that, the pose without its heading if it is near
        the prior in position. Else the pose itself. Sent False before a stage, the search ends
        there with what its fits so far settle on (:meth:`_stopped`). ``scales``: whether its fits
        run the scale fit (:mod:`patriot.pipelines.outline_scale_memory`). Not ``wide`` (a track
        held by :mod:`patriot.pipelines.outline_search_memory`): no turns, slide or sweep.
        ``outcome``, where given, is told how the search ended."""
        outcome = outcome if outcome is not None else SearchOutcome()
        fits: list[tuple[DeckPose, int] | None] = []
        if not (yield Stage("own", 1)):
            return self._stopped(pose, fits, prior)
        seen = views()
        own = self._refine_one(pose, seen, pose, scales)
        mismatched = own is not None and self._mismatched(own[0])
        known = pose.wings
        if (own is None or mismatched) and known in WINGS:  # the solver's wing state may be wrong
            if not (yield Stage("other_wings", 1)):
                return self._stopped(pose, [None if mismatched else own], prior)
            other = next(w for w in WINGS if w != known)
            second = self._refine_one(pose, seen, replace(pose, wings=other), scales)
            if second is not None and not self._mismatched(second[0]):
                own, mismatched = second, False
            elif second is not None or own is not None:
                own, mismatched = second or own, True
        if mismatched:  # a supported fit from the solver's own pose, of the wrong shape: no retries
            outcome.ended = True
            return self._fallback(pose, own[0])
        fits = [own]
        if prior is not None and (own is None or not self._agrees(own[0], prior)):
            if not (yield Stage("prior", 1)):
                return self._stopped(pose, fits, prior)
            fits.append(self._refine_one(_moved_to(pose, prior), seen, pose, scales))
        retry = self.config.retry_turns_deg
        if not wide:
            return self._ended(pose, fits, prior, outcome)
        if all(fit is None for fit in fits) and retry:
            if not (yield Stage("turns", len(retry))):
                return self._stopped(pose, fits, prior)
            fits += self._turned_fits(pose, retry, seen, pose, scales)
        if beside_track:  # a second estimate of a tracked aircraft, not a new one: no wide search
            return self._ended(pose, fits, prior, outcome)
        shifted = self._along_ray(pose, seen) if prior is None else []
        if all(fit is None for fit in fits) and shifted:  # a new aircraft: slide along the ray
            if not (yield Stage("slide", len(shifted) * (1 + len(retry)))):
                return self._stopped(pose, fits, prior)
            for start in shifted:
                fits += self._turned_fits(start, (0.0, *retry), seen, pose, scales)
        sweep = self.config.sweep_turns_deg
        if all(fit is None for fit in fits) and sweep:  # off by more than the turns reach: sweep
            if not (yield Stage("sweep", len(sweep))):
                return self._stopped(pose, fits, prior)
            base = pose if prior is None else _moved_to(pose, prior)
            fits += self._turned_fits(base, sweep, seen, pose, scales)
        return self._ended(pose, fits, prior, outcome)

    def _ended(
        self,
        pose: DeckPose,
        fits: list[tuple[DeckPose, int] | None],
        prior: DeckPose | None,
        outcome: SearchOutcome,
    ) -> DeckPose:
        """:meth:`_settled` of a search that ran every stage it asked for, told to ``outcome``."""
        outcome.ended = True
        outcome.found_nothing = all(fit is None for fit in fits)
        return self._settled(pose, fits, prior)

    def _stopped(
        self, pose: DeckPose, fits: list[tuple[DeckPose, int] | None], prior: DeckPose | None
    ) -> DeckPose:
        """Where the budget stopped a search: what its fits so far settle on (:meth:`_settled`;
        with none run, the solver's pose), with ``outline`` "unrefined" (no fit ran) or
        "cut" (some did)."""
        settled = self._settled(pose, fits, prior)
        return replace(settled, outline="cut" if fits else "unrefined")

    def _settled(
        self, pose: DeckPose, fits: list[tuple[DeckPose, int] | None], prior: DeckPose | None
    ) -> DeckPose:
        """The pose the fits found from its starts settle on (:meth:`_refine_from_starts`)."""
        found = [fit for fit in fits if fit is not None]
        shaped = [fit for fit in found if not self._mismatched(fit[0])]
        if found and not shaped:
            return self._fallback(pose, found[0][0])
        found = shaped
        standing = [fit for fit in found if self._may_stand(fit, prior)]
        if standing:  # the first of the best-supported: the pose's own fit on a tie
            return max(standing, key=lambda item: item[1])[0]
        if found and self._near(pose, prior):  # fits too weak to overrule the prediction
            return replace(pose, yaw_deg=None, heading_contested=True)
        return pose

    def _along_ray(self, pose: DeckPose, views: list[OutlineView]) -> list[DeckPose]:
        """``pose`` moved by each of ``new_aircraft_shifts_m`` along the mean horizontal direction
        from its views' cameras to it (a box-centre position's error lies mostly along that ray)."""
        at = np.array([pose.x, pose.y])
        direction = np.zeros(2)
        for view in views:
            ray = at - np.asarray(view.camera.center[:2], float)
            direction += ray / max(np.linalg.norm(ray), 1e-9)
        if np.linalg.norm(direction) < 1e-9:  # no views, or views from opposite sides
            return []
        direction /= np.linalg.norm(direction)
        return [
            replace(pose, x=float(at[0] + shift * direction[0]), y=float(at[1] + shift * direction[1]))
            for shift in self.config.new_aircraft_shifts_m
        ]

    def _turned_fits(
        self,
        base: DeckPose,
        turns_deg: tuple[float, ...],
        views: list[OutlineView],
        pose: DeckPose,
        scales: bool = True,
    ) -> list[tuple[DeckPose, int] | None]:
        """:meth:`_refine_one` of ``pose`` from ``base`` turned by each of ``turns_deg``."""
        return [
            self._refine_one(replace(base, yaw_deg=base.yaw_deg + turn), views, pose, scales)
            for turn in turns_deg
        ]

    def _may_stand(self, found: tuple[DeckPose, int], prior: DeckPose | None) -> bool:
        """A fit (pose, edge points within 1 px) that agrees with the prior, or has the support to
        overrule it (``min_inliers_to_overrule``), or has no prior to answer to."""
        fitted, inliers = found
        return prior is None or self._agrees(fitted, prior) or inliers >= self.config.min_inliers_to_overrule

    def _agrees(self, fitted: DeckPose, prior: DeckPose) -> bool:
        """A fitted pose within ``prior_agreement_m`` and ``prior_agreement_deg`` of the prediction."""
        turn = abs(wrap_deg((fitted.yaw_deg or 0.0) - (prior.yaw_deg or 0.0)))
        return self._near(fitted, prior) and turn <= self.config.prior_agreement_deg

    def _near(self, pose: DeckPose, prior: DeckPose | None) -> bool:
        """A pose within ``prior_agreement_m`` of the prediction (in position only)."""
        return (
            prior is not None
            and math.hypot(pose.x - prior.x, pose.y - prior.y) <= self.config.prior_agreement_m
        )

    def _refine_one(
        self, start: DeckPose, views: list[OutlineView], pose: DeckPose, scales: bool = True
    ) -> tuple[DeckPose, int] | None:
        """``pose`` refined from ``start`` and its fit's edge points within 1 px, or None where no
        fit is trusted. A pose without ``wings`` (the encdec pipeline's) tries both wing
        models and keeps the fit with more edge points within 1 px. ``scales``: the fits may run
        the scale fit (:meth:`_trusted_fit`)."""
        if not views:
            return None
        known = pose.wings
        trusted = [
            (fit, wings)
            for wings in ([str(known)] if known else list(WINGS))
            if (fit := self._trusted_fit(start, views, wings, scales)) is not None
        ]
        if not trusted:
            return None
        fit, wings = max(trusted, key=lambda item: item[0].inliers)
        refined = replace(
            pose,
            x=fit.x,
            y=fit.y,
            yaw_deg=math.degrees(wrap_rad(fit.yaw)),
            covariance=fit.covariance * self.config.covariance_inflation,
            wings=wings,
            outline_px=round(fit.rms_px, 3),
            outline_median_px=round(fit.median_px, 3),
            outline_points=fit.points,
            outline_scales=(
                None
                if fit.scale_covariance is None
                else (round(fit.length_scale, 4), round(fit.span_scale, 4))
            ),
        )
        return refined, fit.inliers

    def _mismatched(self, refined: DeckPose) -> bool:
        """Whether a refined pose's fit is of a model that is not the aircraft's shape: its median
        point-to-edge distance over ``max_median_residual_px`` (the config's module doc, Shape).
        The disagreement with the keypoint pose beyond its covariance does not tell a wrong shape:
        the keypoint model is off by as much as the mesh, so a matching mesh's fit sits as many σ
        from the keypoint pose as a mismatched one's."""
        limit = self.config.max_median_residual_px
        median = refined.outline_median_px
        return limit is not None and median is not None and float(median) > limit

    @staticmethod
    def _fallback(pose: DeckPose, refined: DeckPose) -> DeckPose:
        """The keypoint pose, marked ``outline = "mismatch"`` with the rejected fit's median
        point-to-edge distance (px)."""
        return replace(pose, outline="mismatch", outline_median_px=refined.outline_median_px)

    def supported(self, fit: OutlineFit) -> bool:
        """Enough of the outline on edges: ``min_points`` found and ``min_inlier_fraction`` within
        1 px, or ``min_supported_inliers`` points within 1 px at ``min_supported_fraction`` (a far
        camera among the views pulls the fraction down while the near ones hold hundreds)."""
        cfg = self.config
        if fit.points < cfg.min_points:
            return False
        return fit.inlier_fraction >= cfg.min_inlier_fraction or (
            fit.inlier_fraction >= cfg.min_supported_fraction and fit.inliers >= cfg.min_supported_inliers
        )

    def _trusted_fit(
        self, start: DeckPose, views: list[OutlineView], wings: str, scales: bool = True
    ) -> OutlineFit | None:
        """The fit from ``start`` with the ``wings`` model, or None where it is not to be trusted;
        with ``scales``, its scales fitted where :meth:`_with_scales` finds the airframe off the
        model."""
        cfg = self.config
        model = self.models(start, wings)
        fit = fit_outline(model, _pose_tuple(start), views, search_px=cfg.search_px, min_edge=cfg.min_edge)
        if (
            fit is not None
            and fit.points >= cfg.min_points
            and not self.supported(fit)
            and fit.inlier_fraction >= cfg.polish_from_fraction
        ):  # on its way but not there (a start ~30° off): one more search schedule from where it ended
            again = fit_outline(
                model, (fit.x, fit.y, fit.yaw), views, search_px=cfg.search_px, min_edge=cfg.min_edge
            )
            fit = again if again is not None and again.inliers > fit.inliers else fit
        if fit is None or not self.supported(fit) or not self._near_start(fit, start):
            return None
        if not np.all(np.isfinite(fit.covariance)):
            return None
        return self._with_scales(fit, start, views, model) if scales else fit

    def _near_start(self, fit: OutlineFit, start: DeckPose) -> bool:
        """A fit within ``max_shift_m`` and ``max_turn_deg`` of its start."""
        cfg = self.config
        turn = math.degrees(abs(wrap_rad(fit.yaw - math.radians(start.yaw_deg or 0.0))))
        return math.hypot(fit.x - start.x, fit.y - start.y) <= cfg.max_shift_m and turn <= cfg.max_turn_deg

    def _with_scales(
        self, fit: OutlineFit, start: DeckPose, views: list[OutlineView], model: OutlineModel
    ) -> OutlineFit:
        """The trusted fit ``fit`` of the model at its own scales, or where the scale fit is on
        (``scale_prior_sigma``) and finds the airframe off the model, the fit of the pose with the
        model's length and span scales from where ``fit`` ended (``scale_search_px``): kept where
        it is supported, near the start, and the larger departure of its scales from 1 lies
        within [``min_scale_departure``, ``max_scale_departure``] (config module doc: Shape)."""
        cfg = self.config
        prior = cfg.scale_prior()
        if prior is None:
            return fit
        scaled = fit_outline(
            model,
            (fit.x, fit.y, fit.yaw),
            views,
            search_px=cfg.scale_search_px,
            min_edge=cfg.min_edge,
            scale_prior=prior,
        )
        if (
            scaled is None
            or not self.supported(scaled)
            or not self._near_start(scaled, start)
            or not np.all(np.isfinite(scaled.covariance))
        ):
            return fit
        departure = max(abs(scaled.length_scale - 1.0), abs(scaled.span_scale - 1.0))
        return scaled if cfg.min_scale_departure <= departure <= cfg.max_scale_departure else fit


def outline_refiner(outline: bool | OutlineConfig) -> OutlineRefiner | None:
    """The refiner a pipeline builder's ``outline`` option asks for: none (False), the defaults
    (True) or the given :class:`OutlineConfig` (e.g. with a per-step ``budget_s`` for a live loop)."""
    if isinstance(outline, OutlineConfig):
        return OutlineRefiner(outline)
    return OutlineRefiner() if outline else None
