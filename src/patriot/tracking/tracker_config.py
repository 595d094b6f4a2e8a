"""The rules of :class:`patriot.tracking.tracker.DeckTracker`: :class:`TrackerConfig`, and the
motion models an aircraft track may follow (:data:`MOTION_MODELS`)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Literal

from patriot.assets import asset_kind
from patriot.errors import PatriotError
from patriot.tracking.association import Gate
from patriot.tracking.filters import ConstantVelocityPoseFilter, FilterConfig, PoseFilter
from patriot.tracking.kinematic import KinematicPoseFilter
from patriot.tracking.lifecycle import PERSON_LIFECYCLE, Lifecycle
from patriot.tracking.measurements import PoseMeasurement
from patriot.tracking.type_belief import TypeBeliefConfig
from patriot.tracking.vehicle_front import FrontConfig

FilterFactory = Callable[[PoseMeasurement, FilterConfig], PoseFilter]
MotionModel = Literal["constant_velocity", "kinematic"]
"""The motion model of a track's filter (:data:`MOTION_MODELS`)."""
MOTION_MODELS: dict[MotionModel, FilterFactory] = {
    "constant_velocity": ConstantVelocityPoseFilter,
    "kinematic": KinematicPoseFilter,
}


@dataclass
class TrackerConfig:
    """Every rule of :class:`DeckTracker`; distances in metres, angles in degrees, times in seconds.

    ``high_confidence``: the fused confidence from which a detection is matched in the first pass
    and may start and confirm a track (of a class without a :class:`Lifecycle` of its own); the
    tracker every run uses (:func:`patriot.pipelines.runner.default_tracker`) sets it to 0.3, the
    keypoint pipelines' pose confidence being a mean heatmap peak. A detection under it, or one
    whose keypoints no aircraft type explains (``TypeEvidence.unexplained``), only keeps a track.
    ``confirm_hits`` / ``confirm_window`` are counted in update steps (frames).
    ``gate_speed_mps`` / ``gate_yaw_rate_dps``: the gates' growth per second a track goes
    unmeasured (:mod:`patriot.tracking.association`), what an asset can do that the motion model
    does not predict: a deck taxi speed (≈ 10 kt) and a taxiing turn rate.
    ``tentative_speed_mps``: the fastest an asset moves on the deck (≈ 20 kt, above the 8.5 m/s
    of the fastest taxi in the shipped scenarios, the built-in one's): a tentative track's velocity
    is a guess, so its distance gate grows by this much a second since its last hit, and not up
    to ``max_gate_m`` only: at five steps a second that is 2 m, at one step every 1.2 s (a slow
    live loop) 12 m, where an aircraft taxiing at 8.5 m/s has moved 10 m and would otherwise start
    a new tentative track at every step and never be confirmed.
    ``continue_lost``: a track confirmed this step that a moving, coasting track of the same kind
    could have become (:mod:`patriot.tracking.continuation`) continues that track (its id, its
    type belief) instead of starting a new one beside a ghost; aircraft and vehicles only (the
    classes tracked by position alone, people, walk at a few metres a second, and a crew member
    confirmed near a hidden one is as likely another crew member).
    ``confirm_at_start``: tracks born at the very first step are confirmed at once (as ByteTrack
    does), so the assets on deck when tracking starts are reported from the first frame.
    ``aircraft_motion``: the motion model of an aircraft track (``MOTION_MODELS``):
    ``"constant_velocity"`` (:class:`patriot.tracking.filters.ConstantVelocityPoseFilter`) or
    ``"kinematic"`` (:class:`patriot.tracking.kinematic.KinematicPoseFilter`: the heading is the
    direction of travel). Every other asset, and an aircraft first seen without a heading, gets the
    constant-velocity filter (people: position only, ``position_only_classes``).
    ``report_tentative``: also report tentative tracks (``state == "tentative"``).
    ``gate_on_innovation``: the distance gate grows with the detection's measurement covariance as
    well as the track's (:mod:`patriot.tracking.association`). Off, a track known to a metre gates
    out detections known to several (the built-in scenario's network-only ``encdec``, σ ≈ 4.5 m:
    the track fell behind an aircraft that sped up, and each detection it missed started a false
    one).
    ``type_belief``: the weights of each track's type and wing belief
    (:class:`patriot.tracking.type_belief.TypeBeliefConfig`).
    ``lifecycles``: birth and death rules of their own for some classes (:class:`Lifecycle`;
    default: people, :data:`PERSON_LIFECYCLE`), in place of ``high_confidence`` (for birth),
    ``confirm_hits``, ``confirm_window``, ``confirm_at_start`` and the coast times; the other
    classes (aircraft, vehicles) follow those.
    ``footprint_rules``: one airframe, one aircraft (module doc). ``merge_overlap``: the share of
    the smaller footprint two tracks must cover together to be one airframe (0.5: two aircraft
    stand clear of each other, wings and tails at most over a neighbour's edge, while one airframe
    measured twice a few metres apart, or as two types, shares 70–80 %). ``merge_after_steps``:
    steps in a row that overlap before a merge (3, as many hits as confirm a track: a moment's
    overlap of two crossing estimates is not enough).
    ``front``: which end of a vehicle is its front, from its travel or a sustained named front
    (:class:`patriot.tracking.vehicle_front.FrontConfig`).
    ``vehicle_motion``: the motion model of a vehicle track once its travel has named its front
    (``MOTION_MODELS``; until then the constant-velocity filter): ``"kinematic"`` (a tractor is
    non-holonomic, it moves along its body, so its heading follows its path through a turn where
    its detections carry no heading) or ``"constant_velocity"``.
    """

    gate_m: float = 3.0
    gate_deg: float = 45.0
    gate_sigmas: float = 4.0
    max_gate_m: float = 12.0
    gate_speed_mps: float = 5.0
    tentative_speed_mps: float = 10.0
    continue_lost: bool = True
    gate_yaw_rate_dps: float = 20.0
    gate_on_innovation: bool = True
    high_confidence: float = 0.5
    low_confidence: float = 0.1
    confirm_hits: int = 3
    confirm_window: int = 5
    max_coast_s: float = 10.0
    max_coast_stationary_s: float = 60.0
    max_coast_sigma_m: float = 3.0
    report_tentative: bool = False
    confirm_at_start: bool = False
    position_only_classes: tuple[str, ...] = ("person",)
    aircraft_motion: MotionModel = "constant_velocity"
    kind: Callable[[str], str] = asset_kind
    default_position_sigma_m: float = 0.5
    default_yaw_sigma_deg: float = 2.0
    confidence_smoothing: float = 0.3
    coast_confidence_half_life_s: float = 2.0
    id_prefix: str = "T"
    filter: FilterConfig = field(default_factory=FilterConfig)
    type_belief: TypeBeliefConfig = field(default_factory=TypeBeliefConfig)
    footprint_rules: bool = True
    merge_overlap: float = 0.5
    merge_after_steps: int = 3
    keypoint_updates: bool = True
    keypoint_gate_false_alarm: float = 1e-3
    keypoint_updates_measured: bool = True
    front: FrontConfig = field(default_factory=FrontConfig)
    vehicle_motion: MotionModel = "kinematic"
    lifecycles: dict[str, Lifecycle] = field(default_factory=lambda: {"person": PERSON_LIFECYCLE})

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            is_number = isinstance(value, float | int) and not isinstance(value, bool)
            if is_number and not (math.isfinite(value) and value >= 0):
                raise PatriotError(f"tracker config: {item.name} must be a number >= 0, got {value!r}")
        if not 0.0 <= self.low_confidence <= self.high_confidence <= 1.0:
            raise PatriotError("tracker config: need 0 <= low_confidence <= high_confidence <= 1")
        if not 1 <= self.confirm_hits <= self.confirm_window:
            raise PatriotError("tracker config: need 1 <= confirm_hits <= confirm_window")
        if not (self.gate_m > 0 and self.gate_deg > 0):
            raise PatriotError("tracker config: gate_m and gate_deg must be > 0")
        if not 0.0 < self.confidence_smoothing <= 1.0:
            raise PatriotError("tracker config: confidence_smoothing must be in (0, 1]")
        if not 0.0 < self.merge_overlap <= 1.0 or self.merge_after_steps < 1:
            raise PatriotError("tracker config: need 0 < merge_overlap <= 1 and merge_after_steps >= 1")
        if not 0.0 < self.keypoint_gate_false_alarm < 1.0:
            raise PatriotError("tracker config: keypoint_gate_false_alarm must be in (0, 1)")
        for name in ("aircraft_motion", "vehicle_motion"):
            if getattr(self, name) not in MOTION_MODELS:
                raise PatriotError(
                    f"tracker config: {name} must be one of {', '.join(MOTION_MODELS)}, "
                    f"got {getattr(self, name)!r}"
                )

    @property
    def tentative_gate(self) -> Gate:
        """The gate of a tentative track (``tentative_speed_mps``, module doc of
        :mod:`patriot.tracking.association`): its distance gate is ``gate_m`` plus that speed times
        the time since its last hit, with no cap."""
        return Gate(
            self.gate_m,
            self.gate_deg,
            self.gate_sigmas,
            math.inf,
            self.tentative_speed_mps,
            self.gate_yaw_rate_dps,
        )

    @property
    def gate(self) -> Gate:
        return Gate(
            self.gate_m,
            self.gate_deg,
            self.gate_sigmas,
            self.max_gate_m,
            self.gate_speed_mps,
            self.gate_yaw_rate_dps,
        )

    def confirm_rule(self, class_name: str) -> tuple[int, int]:
        """(confirm_hits, confirm_window) of a class's tracks: its :class:`Lifecycle`'s, else the
        general ones."""
        rule = self.lifecycles.get(class_name)
        return (rule.confirm_hits, rule.confirm_window) if rule else (self.confirm_hits, self.confirm_window)

    def lifecycle(self, class_name: str) -> Lifecycle | None:
        """The class's own :class:`Lifecycle` (None: the general rules)."""
        return self.lifecycles.get(class_name)

    def birth_confidence(self, class_name: str) -> float:
        """The fused confidence from which a detection of the class starts a track."""
        rule = self.lifecycles.get(class_name)
        return rule.birth_confidence if rule else self.high_confidence

    def confirms_at_start(self, class_name: str) -> bool:
        """Whether the class's tracks born at the very first step are confirmed at once."""
        rule = self.lifecycles.get(class_name)
        return self.confirm_at_start and (rule is None or rule.confirm_at_start)
