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
times ``covariance_inflation`` where it stands alone). The search over the starts lives in
:mod:`patriot.pipelines.outline_search`, the fit from one start in
:mod:`patriot.pipelines.outline_fitting`; this module runs them over a time step.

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
from dataclasses import dataclass, replace

import cv2
import numpy as np

from patriot.assets import aircraft_classes
from patriot.geometry.camera import Camera, project_points
from patriot.geometry.outline import EdgeGradients, OutlineView, edge_gradients, silhouette_mask
from patriot.geometry.pose import planar_pose_to_deck
from patriot.pipelines.outline_budget import OutlineWork, Search, StepBudget, run_searches
from patriot.pipelines.outline_config import OutlineConfig
from patriot.pipelines.outline_fitting import ModelSource, nominal_model, outline_model, pose_tuple
from patriot.pipelines.outline_scale_memory import ScaleKey, ScaleMemory
from patriot.pipelines.outline_search import OutlineSearch
from patriot.pipelines.outline_search_memory import SearchKey, SearchMemory, SearchOutcome
from patriot.pipelines.outline_trust import fuse_outline_with_keypoints
from patriot.records import DeckPose, wrap_deg

# the refiner's names, with those of the modules it is built from that its callers import here
__all__ = [
    "ModelSource",
    "OutlineConfig",
    "OutlineRefiner",
    "OutlineResult",
    "OutlineWork",
    "nominal_model",
    "outline_model",
    "outline_refiner",
]


@dataclass(frozen=True)
class OutlineResult:
    """A time step's refined poses (in the order given) and what refining them took."""

    poses: list[DeckPose]
    work: OutlineWork


def _sees(camera: Camera, pose: DeckPose) -> bool:
    pixel, depth = project_points(camera, np.array([[pose.x, pose.y, 1.0]]))
    return bool(depth[0] > 0 and 0 <= pixel[0, 0] < camera.width and 0 <= pixel[0, 1] < camera.height)


class OutlineRefiner(OutlineSearch):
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
            pose_tuple(given),
            np.asarray(given.covariance, float) * inflation,
            pose_tuple(settled),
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
                triangles = planar_pose_to_deck(model.triangles.reshape(-1, 3), *pose_tuple(other))
                silhouettes[(camera.name, i)] = silhouette_mask(triangles, camera, shape)
            mask |= silhouettes[(camera.name, i)]
        size = 2 * self.config.occluder_margin_px + 1
        return cv2.dilate(mask, np.ones((size, size), np.uint8)) > 0


def outline_refiner(outline: bool | OutlineConfig) -> OutlineRefiner | None:
    """The refiner a pipeline builder's ``outline`` option asks for: none (False), the defaults
    (True) or the given :class:`OutlineConfig` (e.g. with a per-step ``budget_s`` for a live loop)."""
    if isinstance(outline, OutlineConfig):
        return OutlineRefiner(outline)
    return OutlineRefiner() if outline else None
