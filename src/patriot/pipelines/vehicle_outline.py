"""Vehicles' deck pose (x, y, heading) by the outline fit with the vehicle's own mesh.

The aircraft's outline refinement (:func:`patriot.geometry.outline.fit_outline`: the projected
silhouette's edge points searched along their normals for the image's edges, the pose solved by
point-to-line distances over every camera) applied to a support vehicle, with the class's mesh
(:func:`patriot.synth.meshes.asset_mesh`) as its outline model. A box tells a vehicle's pose from
its four edges; the outline, a hundred or more pixels long even for a tractor 80 m away, pins it
down from all of them.

Each fused vehicle pose of a time step (after :mod:`patriot.pipelines.vehicle_heading`) is fitted
from a few starts at its position: where the boxes told its axis, the axis and its reverse (the
mesh is not the same turned by 180°: the seat back, the hitch), each also turned by the
``axis_turns_deg`` (a start a few degrees off can settle a dozen degrees off on a small vehicle);
else every ``sweep_step_deg`` round the turn. A fit is trusted with ``min_points`` edge points
found, ``min_inlier_fraction`` of them within 1 px, a median point-to-edge distance within
``max_median_residual_px`` (the aircraft's shape check), within ``max_turn_deg`` of its start and
no farther
from the boxes' position than they allow (:func:`shift_gate_m`): a small vehicle seen by one
camera can lock onto its shadow or a deck marking a metre along the viewing ray with as good
support as at its place. Where the boxes told no axis, their position was found without knowing
which way the body lies, and a body turned in its box moves its centre by up to half the
difference of its length and width (``axisless_gate``): a tractor seen by three cameras, its
boxes' position 0.6 m off, has its fits land on it, and a gate of 0.5 m refused them all. The trusted fit whose outline lies closest on the edges (the lowest
median point-to-edge distance: a vehicle's mirror image, or the body slid along its length, can
hold as many edge points within 1 px as its pose, not as close) gives the pose's position and axis.

Which end of that axis is the front takes two cues to agree: the end the best fit faces (the
lowest median) and the share of the outline's searched points that lie within 1 px of an edge
(the fit's inlier fraction), the best of the fits that end up facing each end within the shift
gate (turned more than ``max_turn_deg`` or not: a fit that settles off its start's axis still
tells how much of the outline that end holds). Either can mislead alone. The reversed mesh slides
a few decimetres along the body to lay its ends on the vehicle's, and the outline points it then
leaves without an edge drop out of its median point-to-edge distance but count against its
inlier fraction (on a parked tractor seen by one camera the reversed fit's median is the lower on
most steps, its inlier fraction on few); and a long body slid half a metre can hold more of its
outline within 1 px, not as close (a fuel truck seen by two cameras). The margin of the best
fit's end over the other (``front_evidence``, a fraction of the outline; the other end's score
is 0 where none of its fits stayed within the shift gate) is the step's evidence for that end: a
heading (``yaw_axis`` False) where it reaches ``front_margin``, else (the cues disagree, or
hardly differ) an axis (``yaw_axis`` True: not sure); the tracker adds up the evidence of the
steps (:mod:`patriot.tracking.vehicle_front`). The ends are scored on the outline points of the
cameras that see the vehicle finely enough to tell them (``front_view_min_px_per_m``): where a
coarser camera sees it too, its few points, which can favour the reversed mesh on their own,
would be pooled with the finer camera's and turn the margin round, so the fits are run again in
the finer cameras alone and score the ends there (and no front is named where their closest fit
faces the other end). A margin is a difference of two shares of a few dozen to a few hundred
points, and a front is named only where it is also ``front_margin_sigmas`` times its sampling
noise (:meth:`VehicleOutlineFit.front_noise`): a vehicle seen by one camera at 14 px a metre has
about 90 outline points there, and a margin of 0.065 is within the noise. Where no fit is
trusted the pose from the boxes stands.

The silhouettes of the assets nearer to a camera (the aircraft at their fused poses, the other
vehicles), grown by ``occluder_margin_px``, are blocked for the edge search, as for the aircraft.
Too small a vehicle in the images (``min_px_per_m``) is not fitted, or only trusted where it names
its front clearly (``small_min_px_per_m``, ``small_front_margin``), and a time step's fits keep
within a budget (``max_fits_per_step``, ``budget_s``; :func:`fit_vehicles`). Thresholds are
chosen on the validation scenarios ``benchmarks/scenarios/vehicles-towing.json``,
``vehicles-dusk.json``, ``vehicles-parked-low.json`` and ``vehicles-parked-high.json``
(``benchmarks/vehicle_heading.py``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from functools import lru_cache

import cv2
import numpy as np

from patriot.assets import aircraft_classes, load_vehicle
from patriot.errors import PatriotError
from patriot.geometry.camera import Camera
from patriot.geometry.outline import (
    EdgeGradients,
    OutlineFit,
    OutlineModel,
    OutlineView,
    edge_gradients,
    fit_outline,
    mesh_edge_points,
    outline_points,
    silhouette_mask,
    view_inliers,
)
from patriot.geometry.pose import planar_pose_to_deck
from patriot.pipelines.outline import outline_model
from patriot.records import DeckPose, wrap_deg


@dataclass(frozen=True)
class VehicleOutlineConfig:
    """The vehicle outline fit's settings (module docstring); lengths in metres, angles in
    degrees, image quantities in pixels and grey levels per pixel. ``enabled`` False: the boxes'
    pose stands.

    ``min_px_per_m``: a vehicle seen at fewer pixels a metre (:func:`pixels_per_metre`, its
    finest camera) is not fitted, the boxes' pose stands: too few pixels to tell its heading,
    still less its front (8: on the parked validation scenarios rendered at a quarter of full
    size, the fits of vehicles under 8 px a metre name the wrong end on 5 to 30 % of their steps
    and their tracks keep it on up to 29 % of the steps; from 8 on, none). A vehicle seen at
    ``small_min_px_per_m`` or more but under ``min_px_per_m`` is fitted all the same, and its fit
    is taken only where it names the front by ``small_front_margin`` or more (else the boxes'
    pose stands): on the parked validation scenarios at half and at a quarter of full size, the
    fits of vehicles between 5 and 8 px a metre that named the wrong end, or an axis 10° or more
    off, did so by margins up to 0.05, and those naming the right end within 5° by 0.08 to 0.41;
    under 5 px a metre a fit named the wrong end by 0.2. A fit in that band is also taken only
    where it holds ``small_min_inlier_fraction`` of its outline points within 1 px of an edge
    (on the parked validation scenarios at a quarter of full size every fit between 5 and 8 px a
    metre holds 0.61 to 0.98, those it takes 0.66 or more: a small outline of a few dozen points
    that a body of another shape lies on holds about half of them, and its front and even its axis
    are guesses). ``front_view_min_px_per_m``: the
    ends' scores that name the front (:class:`VehicleOutlineFit`) count the outline points of the
    cameras that see the vehicle at that many pixels a metre or more (:func:`pixels_per_metre`
    of each camera) and no others; a coarser camera's points still place the fit (5: the size
    gate's floor; on the parked validation scenarios at half size a tractor seen at 14 px a metre
    by one camera, whose fit there holds the two ends about as well, and at 4.3 by another, whose
    fit alone names the wrong end by 0.095, had the wrong end named by 0.02 to 0.09 with the
    points of both pooled, on every step). ``front_margin_sigmas``: a front is named only where
    the margin is also that many times its own sampling noise, √(2 p (1 − p) / n) for n outline
    points scored at a share p (the two ends' mean): the fewer the pixels a metre, the fewer the
    points and the larger the margin a front needs (1.5: on the parked validation scenarios at
    half size, with the labelled boxes, the one wrong front, that tractor's from its finer
    camera alone, led by 0.065 over 94 points at 0.68, 1.0 times its noise; the right fronts led
    by 1.9 (the fuel truck, 0.099 over 190 points) to 5 times theirs). ``max_fits_per_step`` (fits: searches
    from one start pose) and ``budget_s`` (wall seconds from the stage's start): a time step's
    vehicles are fitted largest outline first while both hold; a vehicle reached after either
    ran out keeps the boxes' pose, marked ``outline="unrefined"`` (None: no bound).
    ``axisless_gate``: the shift gate of a pose without an axis is at least half its class's
    length less its width (:func:`shift_gate_m`)."""

    enabled: bool = True
    search_px: tuple[float, ...] = (6.0, 4.0, 3.0, 2.0, 2.0)  # the aircraft's schedule
    min_edge: float = 8.0  # the aircraft's floor: contrast edges, not deck texture
    min_points: int = 40
    min_inlier_fraction: float = 0.4
    min_shift_gate_m: float = 0.5
    shift_gate_sigmas: float = 3.0
    axisless_gate: bool = True
    max_turn_deg: float = 15.0
    axis_turns_deg: tuple[float, ...] = (0.0, -6.0, 6.0)
    sweep_step_deg: float = 30.0
    max_median_residual_px: float = 0.6  # the aircraft's shape bound
    # inlier fraction; 0 to 0.05 track the same on the validation runs but one (front_margin_sweep)
    front_margin: float = 0.02
    occluder_margin_px: int = 2
    covariance_inflation: float = 4.0
    min_px_per_m: float = 8.0  # chosen on the parked validation scenarios at a quarter size
    small_min_px_per_m: float = 5.0
    small_front_margin: float = 0.1
    small_min_inlier_fraction: float = 0.6
    front_view_min_px_per_m: float = 5.0
    front_margin_sigmas: float = 1.5
    max_fits_per_step: int | None = None
    budget_s: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_px_per_m) and self.min_px_per_m >= 0.0):
            raise PatriotError(f"vehicle outline: min_px_per_m must be >= 0, got {self.min_px_per_m}")
        if not (math.isfinite(self.small_min_px_per_m) and self.small_min_px_per_m >= 0.0):
            raise PatriotError(
                f"vehicle outline: small_min_px_per_m must be >= 0, got {self.small_min_px_per_m}"
            )
        if not math.isfinite(self.small_front_margin):
            raise PatriotError(
                f"vehicle outline: small_front_margin must be finite, got {self.small_front_margin}"
            )
        if not (
            math.isfinite(self.small_min_inlier_fraction) and 0.0 <= self.small_min_inlier_fraction <= 1.0
        ):
            raise PatriotError(
                "vehicle outline: small_min_inlier_fraction must be in [0, 1], "
                f"got {self.small_min_inlier_fraction}"
            )
        if not (math.isfinite(self.front_margin_sigmas) and self.front_margin_sigmas >= 0.0):
            raise PatriotError(
                f"vehicle outline: front_margin_sigmas must be >= 0, got {self.front_margin_sigmas}"
            )
        if not (math.isfinite(self.front_view_min_px_per_m) and self.front_view_min_px_per_m >= 0.0):
            raise PatriotError(
                f"vehicle outline: front_view_min_px_per_m must be >= 0, got {self.front_view_min_px_per_m}"
            )
        if self.max_fits_per_step is not None and self.max_fits_per_step < 0:
            raise PatriotError(
                f"vehicle outline: max_fits_per_step must be >= 0, got {self.max_fits_per_step}"
            )
        if self.budget_s is not None and not (math.isfinite(self.budget_s) and self.budget_s >= 0.0):
            raise PatriotError(f"vehicle outline: budget_s must be >= 0, got {self.budget_s}")


@lru_cache(maxsize=8)
def vehicle_outline_model(class_name: str) -> OutlineModel:
    """The outline model of a vehicle class: its mesh's triangles and edge points, model frame (m)."""
    from patriot.synth.meshes import asset_mesh

    triangles = asset_mesh(class_name).positions.astype(float).reshape(-1, 3, 3)
    return OutlineModel(triangles, mesh_edge_points(triangles))


@dataclass(frozen=True)
class VehicleOutlineFit:
    """A vehicle's outline result: ``fit`` (the trusted fit of the lowest median point-to-edge
    distance, None: none), ``end_scores`` (the best inlier fraction, over the cameras that can tell
    the front (``front_view_min_px_per_m``), of the fits within the shift gate facing the end
    ``fit`` faces and the other end, 0 without one), ``fits`` (fits run) and ``front_points``
    (the outline points those scores count, the best fit's of the end ``fit`` faces; None: not
    counted, no noise bound on the margin)."""

    fit: OutlineFit | None
    end_scores: tuple[float, float]
    fits: int
    front_points: int | None = None

    def front_noise(self) -> float:
        """The sampling noise of :attr:`front_evidence`: √(2 p (1 − p) / n) for the
        ``front_points`` n at the ends' mean share p (0 where not counted; inf without points)."""
        if self.front_points is None:
            return 0.0
        if self.front_points <= 0:
            return math.inf
        share = min(max(0.5 * (self.end_scores[0] + self.end_scores[1]), 0.0), 1.0)
        return math.sqrt(2.0 * share * (1.0 - share) / self.front_points)

    @property
    def front_evidence(self) -> float:
        """The score of the end ``fit`` faces less the other's (a fraction of the outline;
        negative: the cues disagree)."""
        return self.end_scores[0] - self.end_scores[1]


def shift_gate_m(pose: DeckPose, config: VehicleOutlineConfig) -> float:
    """How far (m) an outline fit may move from the boxes' position: ``shift_gate_sigmas`` × the
    larger σ of the pose's position covariance, at least ``min_shift_gate_m`` (a hull fitted to a
    vehicle's boxes is off by up to a few decimetres on the validation scenario, whatever its σ)
    and, for a pose without an axis (``axisless_gate``), at least half its class's length less
    its width (:func:`vehicle_footprint_m`: how far the centre of a body turned within its box
    can lie from where the boxes put it)."""
    floor = config.min_shift_gate_m
    if config.axisless_gate and pose.yaw_deg is None:
        length, width = vehicle_footprint_m(pose.class_name)
        floor = max(floor, 0.5 * (length - width))
    if pose.covariance is None:
        return floor
    block = np.asarray(pose.covariance, dtype=float)[:2, :2]
    if not np.all(np.isfinite(block)):
        return floor
    sigma = math.sqrt(max(float(np.linalg.eigvalsh(block).max()), 0.0))
    return max(floor, config.shift_gate_sigmas * sigma)


@lru_cache(maxsize=8)
def vehicle_footprint_m(class_name: str) -> tuple[float, float]:
    """(length, width) of a vehicle class, metres (its asset's size); (0, 0) for a class
    without one."""
    try:
        vehicle = load_vehicle(class_name)
    except PatriotError:
        return 0.0, 0.0
    return float(vehicle.length), float(vehicle.width)


def start_headings(pose: DeckPose, config: VehicleOutlineConfig) -> list[float]:
    """The headings (degrees) to fit from: the pose's axis and its reverse, each turned by the
    ``axis_turns_deg``, or a sweep every ``sweep_step_deg``."""
    if pose.yaw_deg is not None:
        return [float(pose.yaw_deg) + end + turn for end in (0.0, 180.0) for turn in config.axis_turns_deg]
    return [float(a) for a in np.arange(0.0, 360.0, config.sweep_step_deg)]


def fit_vehicle(
    pose: DeckPose, views: list[OutlineView], config: VehicleOutlineConfig | None = None
) -> VehicleOutlineFit:
    """The outline fits of vehicle ``pose`` from each of :func:`start_headings` (module docstring).
    Where some of ``views`` see it too coarsely to tell its front (:func:`front_cameras`), the
    ends are scored by the fits in the other views alone, run again from the same starts; no
    front where their closest fit faces the other end from the fit of all the views."""
    config = config or VehicleOutlineConfig()
    trusted, placed = _fits(pose, views, config)
    runs = len(start_headings(pose, config))
    if not trusted:
        return VehicleOutlineFit(None, (0.0, 0.0), runs)
    best = min(trusted, key=lambda fit: fit.median_px)
    telling = front_cameras(pose, views, config)
    if len(telling) < len({view.camera.name for view in views}):
        fine = [view for view in views if view.camera.name in telling]
        trusted, placed = _fits(pose, fine, config) if fine else ([], [])
        runs += len(start_headings(pose, config)) if fine else 0
        if not trusted or not _facing(min(trusted, key=lambda fit: fit.median_px), best):
            return VehicleOutlineFit(best, (0.0, 0.0), runs)
    scored = [(front_score(fit, telling), fit) for fit in placed]
    facing = [_facing(fit, best) for fit in placed]
    same = max(
        ((f, fit) for (f, fit), ok in zip(scored, facing, strict=True) if ok), default=None, key=_first
    )
    other = max((f for (f, _), ok in zip(scored, facing, strict=True) if not ok), default=0.0)
    if same is None:
        return VehicleOutlineFit(best, (0.0, other), runs, 0)
    points = sum(s for name, (_, s) in view_inliers(same[1]).items() if name in telling)
    return VehicleOutlineFit(best, (same[0], other), runs, points)


def _first(pair: tuple[float, OutlineFit]) -> float:
    return pair[0]


def _facing(fit: OutlineFit, reference: OutlineFit) -> bool:
    """True when ``fit`` faces the end ``reference`` faces (headings within 90°)."""
    return abs(wrap_deg(math.degrees(fit.yaw - reference.yaw))) <= 90.0


def _fits(
    pose: DeckPose, views: list[OutlineView], config: VehicleOutlineConfig
) -> tuple[list[OutlineFit], list[OutlineFit]]:
    """(trusted, placed): the fits of ``pose`` in ``views`` from each of :func:`start_headings`
    that the shift gate keeps (placed), and of those the ones that also pass the turn and shape
    checks (trusted; module docstring)."""
    model = vehicle_outline_model(pose.class_name)
    trusted: list[OutlineFit] = []
    placed: list[OutlineFit] = []
    gate_m = shift_gate_m(pose, config)
    for heading in start_headings(pose, config):
        fit = fit_outline(
            model,
            (pose.x, pose.y, math.radians(heading)),
            views,
            search_px=config.search_px,
            min_edge=config.min_edge,
        )
        if fit is None:
            continue
        if math.hypot(fit.x - pose.x, fit.y - pose.y) > gate_m:
            continue
        placed.append(fit)
        if abs(wrap_deg(math.degrees(fit.yaw) - heading)) > config.max_turn_deg:
            continue
        if (
            fit.points < config.min_points
            or fit.inlier_fraction < config.min_inlier_fraction
            or fit.median_px > config.max_median_residual_px
        ):
            continue
        if np.all(np.isfinite(fit.covariance)):
            trusted.append(fit)
    return trusted, placed


def front_cameras(pose: DeckPose, views: list[OutlineView], config: VehicleOutlineConfig) -> frozenset[str]:
    """The names of the cameras of ``views`` that see the vehicle ``pose`` at
    ``front_view_min_px_per_m`` pixels a metre or more (:func:`pixels_per_metre`): those whose
    outline may name its front."""
    return frozenset(
        view.camera.name
        for view in views
        if pixels_per_metre(pose, [view.camera]) >= config.front_view_min_px_per_m
    )


def front_score(fit: OutlineFit, cameras: frozenset[str]) -> float:
    """The share of ``fit``'s outline points in ``cameras`` that lie within 1 px of an edge
    (:func:`patriot.geometry.outline.view_inliers`; 0 where those cameras searched none)."""
    counts = [count for name, count in view_inliers(fit).items() if name in cameras]
    searched = sum(s for _, s in counts)
    return sum(i for i, _ in counts) / searched if searched else 0.0


def refined_pose(pose: DeckPose, result: VehicleOutlineFit, config: VehicleOutlineConfig) -> DeckPose:
    """``pose`` at the outline fit's (x, y, yaw) with its covariance × ``covariance_inflation``:
    a heading where the end the fit faces scores ``front_margin`` or more above the other, and
    ``front_margin_sigmas`` times the margin's noise (:meth:`VehicleOutlineFit.front_noise`; with
    that margin as ``front_evidence``), else an axis in (−90°, 90°]; the pose unchanged without a
    trusted fit."""
    fit = result.fit
    if fit is None:
        return pose
    heading = wrap_deg(math.degrees(fit.yaw))
    evidence = result.front_evidence
    front_known = (
        evidence >= config.front_margin and evidence >= config.front_margin_sigmas * result.front_noise()
    )
    if not front_known:
        heading = math.remainder(heading, 180.0)
        heading = 90.0 if heading == -90.0 else heading
    return replace(
        pose,
        x=fit.x,
        y=fit.y,
        yaw_deg=float(heading),
        yaw_axis=not front_known,
        front_evidence=round(result.front_evidence, 4) if front_known else None,
        covariance=fit.covariance * config.covariance_inflation,
        outline_px=round(fit.rms_px, 3),
        outline_median_px=round(fit.median_px, 3),
        outline_points=fit.points,
    )


def occluder_mask(
    camera: Camera, pose: DeckPose, others: list[DeckPose], shape: tuple[int, int], margin_px: int
) -> np.ndarray | None:
    """(H, W) bool: the silhouettes in ``camera`` of the aircraft and vehicles of ``others`` nearer
    to it than ``pose`` (an aircraft with its ``wings``, default spread), grown by ``margin_px``;
    None where none is nearer."""
    aircraft = set(aircraft_classes())
    distance = float(np.linalg.norm(camera.center[:2] - [pose.x, pose.y]))
    mask = np.zeros(shape, np.uint8)
    for other in others:
        if other is pose or other.yaw_deg is None:
            continue
        if float(np.linalg.norm(camera.center[:2] - [other.x, other.y])) >= distance:
            continue
        if other.class_name in aircraft:
            model = outline_model(other.class_name, other.wings or "spread")
        else:
            model = vehicle_outline_model(other.class_name)
        triangles = planar_pose_to_deck(
            model.triangles.reshape(-1, 3), other.x, other.y, math.radians(other.yaw_deg)
        )
        mask |= silhouette_mask(triangles, camera, shape)
    if not mask.any():
        return None
    size = 2 * margin_px + 1
    return cv2.dilate(mask, np.ones((size, size), np.uint8)) > 0


def outline_point_count(pose: DeckPose, views: list[OutlineView]) -> int:
    """The outline points of the vehicle ``pose`` in ``views``: its mesh's edge points on the
    silhouette's rim, at most one a pixel, off the blocked pixels, summed over the views, at its
    heading (0 without one: the count hardly depends on it). What the fit has to work with."""
    model = vehicle_outline_model(pose.class_name)
    start = (pose.x, pose.y, math.radians(pose.yaw_deg or 0.0))
    return sum(
        len(outline_points(model, start, view.camera, view.gradients.shape, view.blocked)[0])
        for view in views
    )


def pixels_per_metre(pose: DeckPose, cameras: list[Camera]) -> float:
    """How many pixels a metre at the vehicle ``pose`` spans in the finest of ``cameras``: the
    focal length (px, the geometric mean of fx and fy) over the range from the camera centre to
    the middle of the vehicle's height (m); 0 without a camera."""
    model = vehicle_outline_model(pose.class_name)
    middle = np.array([pose.x, pose.y, 0.5 * float(model.triangles[..., 2].max())])
    return max(
        (
            math.sqrt(float(camera.K[0, 0]) * float(camera.K[1, 1]))
            / max(float(np.linalg.norm(camera.center - middle)), 1e-6)
            for camera in cameras
        ),
        default=0.0,
    )


@dataclass(frozen=True)
class VehicleWork:
    """What a time step's vehicle fits did: ``results`` (index in the poses → its fit result),
    ``counts`` (index → its :func:`outline_point_count`, every vehicle with a view),
    ``px_per_m`` (index → its :func:`pixels_per_metre`, the same vehicles), ``small``
    (indices of the vehicles too few pixels to fit), ``unrefined`` (those the budget reached no
    more), ``fits`` (fits run)."""

    results: dict[int, VehicleOutlineFit]
    counts: dict[int, int]
    px_per_m: dict[int, float]
    small: tuple[int, ...] = ()
    unrefined: tuple[int, ...] = ()

    @property
    def fits(self) -> int:
        return sum(result.fits for result in self.results.values())


def fit_vehicles(
    poses: list[DeckPose],
    vehicle_classes: set[str] | frozenset[str] | dict[str, object],
    images: dict[str, np.ndarray],
    cameras: dict[str, Camera],
    config: VehicleOutlineConfig | None = None,
) -> VehicleWork:
    """The outline fits of each vehicle of ``vehicle_classes`` among ``poses`` in the cameras its
    boxes came from (``cameras`` of the fused pose) that have an image, the occluders every pose
    with a heading; largest outline first, within the step's budget (:class:`VehicleOutlineConfig`)."""
    config = config or VehicleOutlineConfig()
    start = time.perf_counter()
    gradients: dict[str, EdgeGradients] = {}
    candidates: list[tuple[int, int, list[OutlineView]]] = []
    small = []
    counts: dict[int, int] = {}
    resolution: dict[int, float] = {}
    for index, pose in enumerate(poses):
        names = sorted({n for n in pose.cameras if n in images and n in cameras})
        if pose.class_name not in vehicle_classes or not names:
            continue
        views = []
        for name in names:
            if name not in gradients:
                gradients[name] = edge_gradients(images[name])
            blocked = occluder_mask(
                cameras[name], pose, poses, images[name].shape[:2], config.occluder_margin_px
            )
            views.append(OutlineView(cameras[name], gradients[name], blocked))
        resolution[index] = pixels_per_metre(pose, [cameras[name] for name in names])
        counts[index] = outline_point_count(pose, views)
        if resolution[index] < min(config.min_px_per_m, config.small_min_px_per_m):
            small.append(index)
        else:
            candidates.append((index, counts[index], views))
    results: dict[int, VehicleOutlineFit] = {}
    unrefined = []
    fits_left = config.max_fits_per_step
    deadline = None if config.budget_s is None else start + config.budget_s
    for index, _, views in sorted(candidates, key=lambda c: (-c[1], c[0])):
        starts = len(start_headings(poses[index], config))
        out_of_time = deadline is not None and time.perf_counter() >= deadline
        if out_of_time or (fits_left is not None and starts > fits_left):
            unrefined.append(index)
            continue
        results[index] = fit_vehicle(poses[index], views, config)
        if fits_left is not None:
            fits_left -= starts
    return VehicleWork(results, counts, resolution, tuple(small), tuple(sorted(unrefined)))


def taken(result: VehicleOutlineFit, px_per_m: float, config: VehicleOutlineConfig) -> bool:
    """Whether a vehicle's fit ``result`` sets its pose: from ``min_px_per_m`` pixels a metre on,
    always; below, only where it names the front by ``small_front_margin`` or more and holds
    ``small_min_inlier_fraction`` of its outline within 1 px."""
    if px_per_m >= config.min_px_per_m:
        return True
    return (
        result.fit is not None
        and result.front_evidence >= config.small_front_margin
        and result.fit.inlier_fraction >= config.small_min_inlier_fraction
    )


def refine_vehicles(
    poses: list[DeckPose],
    vehicle_classes: set[str] | frozenset[str] | dict[str, object],
    images: dict[str, np.ndarray],
    cameras: dict[str, Camera],
    config: VehicleOutlineConfig | None = None,
) -> tuple[list[DeckPose], int]:
    """(``poses`` with each vehicle of ``vehicle_classes`` refined by its outline
    (:func:`fit_vehicles`, :func:`refined_pose`; a vehicle the budget did not reach marked
    ``outline="unrefined"``), fits run); the other poses as given."""
    config = config or VehicleOutlineConfig()
    if not config.enabled:
        return poses, 0
    work = fit_vehicles(poses, vehicle_classes, images, cameras, config)
    out = []
    for index, pose in enumerate(poses):
        if index in work.results and taken(work.results[index], work.px_per_m[index], config):
            pose = refined_pose(pose, work.results[index], config)
        elif index in work.unrefined:
            pose = replace(pose, outline="unrefined")
        out.append(pose)
    return out, work.fits


def add_vehicle_outlines(
    poses: list[DeckPose],
    vehicle_classes: set[str] | frozenset[str] | dict[str, object],
    images: dict[str, np.ndarray] | None,
    cameras: dict[str, Camera],
    config: VehicleOutlineConfig,
    stage_seconds: dict[str, float],
    stage_counts: dict[str, int],
) -> list[DeckPose]:
    """:func:`refine_vehicles` as a pipeline stage: its time in ``stage_seconds["vehicle_outline"]``,
    its fits in ``stage_counts["vehicle_outline_fits"]`` and the vehicles the budget did not reach
    in ``stage_counts["vehicle_outline_unrefined"]``; the poses unchanged without images."""
    if not images or not config.enabled:
        return poses
    start = time.perf_counter()
    refined, fits = refine_vehicles(poses, vehicle_classes, images, cameras, config)
    stage_seconds["vehicle_outline"] = time.perf_counter() - start
    stage_counts["vehicle_outline_fits"] = fits
    stage_counts["vehicle_outline_unrefined"] = sum(p.outline == "unrefined" for p in refined)
    return refined
