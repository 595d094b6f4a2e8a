"""The deck tracker: fused poses per time step → tracks with stable ids, through occlusion.

Each :meth:`DeckTracker.update` call (one time step):

1. predicts every track to ``t`` with its filter (:mod:`patriot.tracking.filters`);
2. drops detections under ``low_confidence``; splits the rest at ``high_confidence``;
3. first pass: confirmed and coasting tracks ↔ high-confidence detections (Hungarian, gated,
   :mod:`patriot.tracking.association`);
4. second pass (ByteTrack, Zhang et al. 2022): those tracks left unmatched ↔ low-confidence
   detections, so a poorly seen aircraft keeps its track, while a low-confidence detection alone
   never starts one;
5. tentative tracks ↔ the high-confidence detections left; each one still left starts a
   tentative track;
6. keypoints no pose was solved from (``keypoints``: :class:`patriot.records.KeypointMeasurement`,
   an aircraft seen by too few of them, e.g. abeam the island) update the established aircraft
   tracks they gate with, as reprojection residuals of the predicted pose
   (:mod:`patriot.tracking.keypoint_update`): such a track is measured, not coasting, and a
   turning aircraft's heading follows the turn instead of running away;
7. lifecycle: a tentative track is confirmed after ``confirm_hits`` hits within its first
   ``confirm_window`` steps and deleted as soon as it can no longer make it; a confirmed track
   without a measurement is ``coasting`` (pose predicted, ``predicted=True``) and is deleted after
   ``max_coast_s`` unseen (``max_coast_stationary_s`` for a parked one: an aircraft hidden behind
   the island or another aircraft keeps its id), or sooner, once a moving track's predicted
   position is no longer known to ``max_coast_sigma_m`` (the larger σ of its (x, y) covariance):
   a track born of a few noisy detections has a velocity known to metres a second and would
   otherwise wander the deck for ``max_coast_s`` as a false aircraft (the built-in scenario's
   ``encdec`` run: ≈ 4 a time step before this rule; 0.3–0.5 with it, the pipeline's one-camera
   duplicate cut and its calibrated covariances), while a well-tracked aircraft's prediction
   stays within a metre or two through seconds of occlusion.
   Classes with a :class:`Lifecycle` of their own (``lifecycles``; people by default,
   :data:`PERSON_LIFECYCLE`) are born, confirmed and deleted by it instead: a shadow or a deck
   marking that a detector reports now and then starts no person track.

Measurement noise is each detection's ``covariance`` when it has one, else ``sigma / confidence``
(``default_*_sigma``). Classes in ``position_only_classes`` (people) are tracked by position alone.
A detection whose heading is an axis (``yaw_axis``: a vehicle's yaw modulo 180°) is
associated by position; once matched, the track turns the axis into a heading
(:mod:`patriot.tracking.heading_axis`, ``axis_min_speed_mps``) or uses its position only.
A detection associates with a track of the same ``kind`` (default :func:`patriot.assets.asset_kind`:
every aircraft type is one kind, as in the fusion): a detector that calls an F/A-18 an E-2 in one
camera or frame does not start a second track. A track's class and wing state are the argmax of its
belief (:mod:`patriot.tracking.type_belief`), updated each measured step from its detections'
classes and, where the solver fitted several types (``DeckPose.type_evidence``), how well each
fitted; the tracks report ``type_confidence`` and ``wings_confidence``, and a track unsure of its
type asks the solver, through :meth:`DeckTracker.predictions`, to fit its rivals too.

One airframe is one aircraft (``footprint_rules``, :mod:`patriot.tracking.footprint`): an aircraft
detection left to start a track, and a tentative aircraft track, inside the footprint of an
aircraft track measured this step (its type's length × span at its pose) are taken for a second
detection of that aircraft: no track is born (its type evidence goes to the aircraft's track).
Two established aircraft tracks whose footprints share at least ``merge_overlap`` of the smaller
one for ``merge_after_steps`` steps in a row are merged into the older (its id stays).

Example::

    tracker = DeckTracker(TrackerConfig(max_coast_s=8.0))
    for record in fused_records:                      # PosesRecord per frame
        tracked = tracker.update(record.t, record.assets)
        out.append(PosesRecord(record.frame, record.t, None, tracked))
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace

import numpy as np

from patriot.assets import Wings, aircraft_classes, asset_kind, load_aircraft, wing_state
from patriot.errors import PatriotError
from patriot.records import DeckPose, Track, TypeEvidence, wrap_deg
from patriot.tracking.association import Gate, assign, association_cost, position_sigma_m
from patriot.tracking.corrections import Correction, CorrectionMemory
from patriot.tracking.filters import ConstantVelocityPoseFilter, FilterConfig, PoseFilter, PoseMeasurement
from patriot.tracking.footprint import Footprint, aircraft_footprint, footprint_overlap
from patriot.tracking.fusion import pose_covariance
from patriot.tracking.heading_axis import heading_from_axis
from patriot.tracking.keypoint_measurement import KeypointMeasurement
from patriot.tracking.keypoint_update import (
    TrackPrediction,
    associate_keypoints,
    gate_covariance,
    projection_measurement,
)
from patriot.tracking.kinematic import KinematicPoseFilter
from patriot.tracking.lifecycle import PERSON_LIFECYCLE, Lifecycle
from patriot.tracking.type_belief import TypeBelief, TypeBeliefConfig

FilterFactory = Callable[[PoseMeasurement, FilterConfig], PoseFilter]
MOTION_MODELS: dict[str, FilterFactory] = {
    "constant_velocity": ConstantVelocityPoseFilter,
    "kinematic": KinematicPoseFilter,
}


@dataclass
class TrackerConfig:
    """Every rule of :class:`DeckTracker`; distances in metres, angles in degrees, times in seconds.

    ``confirm_hits`` / ``confirm_window`` are counted in update steps (frames).
    ``gate_speed_mps`` / ``gate_yaw_rate_dps``: the gates' growth per second a track goes
    unmeasured (:mod:`patriot.tracking.association`), what an asset can do that the motion model
    does not predict: a deck taxi speed (≈ 10 kt) and a taxiing turn rate.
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
    ``axis_min_speed_mps``: how fast a track without a heading must move for its direction of
    travel to name the front of a heading axis (:mod:`patriot.tracking.heading_axis`).
    """

    gate_m: float = 3.0
    gate_deg: float = 45.0
    gate_sigmas: float = 4.0
    max_gate_m: float = 12.0
    gate_speed_mps: float = 5.0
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
    aircraft_motion: str = "constant_velocity"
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
    axis_min_speed_mps: float = 1.0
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
        if self.aircraft_motion not in MOTION_MODELS:
            raise PatriotError(
                f"tracker config: aircraft_motion must be one of {', '.join(MOTION_MODELS)}, "
                f"got {self.aircraft_motion!r}"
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


@dataclass
class _TrackEntry:
    """The tracker's own bookkeeping for one track (the public snapshot is :class:`Track`).

    ``serial``: the order of birth (the older of two tracks has the smaller); ``evidence`` and
    ``wings_seen``: the type evidence and wing states of this step's detections, for the belief
    (a newborn's belief has taken its first detection's at once: ``observed``); ``side_number``:
    the side number an operator gave the track (None: none given), reported with it."""

    id: str
    serial: int
    filter: PoseFilter
    born_t: float
    last_seen_t: float
    confidence: float
    belief: TypeBelief
    state: str = "tentative"
    hits: int = 1
    steps: int = 1
    evidence: list[TypeEvidence] = field(default_factory=list)
    wings_seen: list[Wings] = field(default_factory=list)
    observed: tuple[list[TypeEvidence], list[Wings]] = field(default_factory=lambda: ([], []))
    side_number: str | None = None

    @property
    def class_name(self) -> str:
        """The track's class: its belief's most probable one."""
        return self.belief.best()[0]

    def take(self, detection: DeckPose) -> None:
        """Keep a detection's type evidence and wing state for this step's belief update."""
        self.evidence.append(_type_evidence(detection))
        wings = wing_state(detection.wings)
        if wings is not None:
            self.wings_seen.append(wings)

    def observe(self) -> None:
        """Update the belief with this step's evidence, if any (a measured step)."""
        if self.evidence or self.wings_seen:
            self.belief.observe(self.evidence, self.wings_seen)
        self.observed = (self.evidence, self.wings_seen)
        self.evidence, self.wings_seen = [], []


def _type_evidence(detection: DeckPose) -> TypeEvidence:
    """A detection's type evidence: the pipeline's, else its class at its confidence."""
    if detection.type_evidence is not None:
        return detection.type_evidence
    return TypeEvidence(votes=((detection.class_name, float(detection.confidence)),))


class DeckTracker:
    """Multi-asset tracker on the deck plane (module doc). ``update`` once per time step."""

    def __init__(
        self, config: TrackerConfig | None = None, filter_factory: FilterFactory | None = None
    ) -> None:
        self.config = config or TrackerConfig()
        self.filter_factory: FilterFactory | None = filter_factory
        self._entries: list[_TrackEntry] = []
        self._next_number = 1
        self._t: float | None = None
        self._overlap_steps: dict[tuple[int, int], int] = {}  # (older, younger serial) → steps in a row
        self.corrections = CorrectionMemory()

    @property
    def tracks(self) -> list[Track]:
        """Snapshots of every live track (tentative ones included), in order of their ids."""
        return [self._snapshot(entry) for entry in self._entries]

    def predictions(self, t: float) -> list[DeckPose]:
        """Where the confirmed and coasting tracks are expected at time ``t`` [s] (the filters'
        predictions; the tracker itself is not changed): one :class:`DeckPose` each, as ``update``
        reports them, and, for a track unsure of its type, ``type_candidates``: the types
        for the solver to fit (:meth:`TypeBelief.candidates`, most probable first). Empty before
        the first update."""
        if self._t is None:
            return []
        dt = max(0.0, float(t) - self._t)
        out = []
        for entry in self._entries:
            if entry.state == "tentative":
                continue
            ahead = copy.deepcopy(entry)
            ahead.filter.predict(dt)
            pose = self._snapshot(ahead).to_pose()
            candidates = entry.belief.candidates()
            if len(candidates) > 1:
                pose.type_candidates = tuple(candidates)
            out.append(pose)
        return out

    def update(
        self, t: float, detections: list[DeckPose], keypoints: list[KeypointMeasurement] | None = None
    ) -> list[DeckPose]:
        """Advance to time ``t`` [s] with this step's (fused) detections and the keypoints no pose
        was solved from (``keypoints``, module doc step 6); return the reported tracks.

        Returns one :class:`DeckPose` per confirmed or coasting track (and tentative ones when
        ``report_tentative``): id = track id, filtered pose, covariance, and the track fields
        ``state``, ``predicted`` (no measurement this step), ``last_seen_t``, ``age_s``, ``stationary``.
        """
        t = float(t)
        if not math.isfinite(t) or (self._t is not None and t < self._t):
            raise PatriotError(f"tracker: time t={t} is not after the previous step t={self._t}")
        first_step = self._t is None
        dt = 0.0 if first_step else t - self._t
        self._t = t
        cfg = self.config
        detections = self.corrections.screen(t, detections, cfg.low_confidence, cfg.high_confidence)
        for entry in self._entries:
            entry.filter.predict(dt)
            entry.steps += 1

        checked = [self._checked(detection, index) for index, detection in enumerate(detections)]
        high = [d for d in checked if d.confidence >= cfg.high_confidence]
        low = [d for d in checked if cfg.low_confidence <= d.confidence < cfg.high_confidence]

        predicted = [self._snapshot(entry).to_pose() for entry in self._entries]
        established = [row for row, entry in enumerate(self._entries) if entry.state != "tentative"]
        tentative = [row for row, entry in enumerate(self._entries) if entry.state == "tentative"]
        for row in tentative:  # a tentative track's velocity is a guess: no gate growth from it
            predicted[row].covariance = None
        matched: set[int] = set()

        def match(
            rows: list[int], pool: list[DeckPose], columns: list[int], confirming: bool = False
        ) -> list[int]:
            """Assign ``pool[columns]`` to the tracks ``rows``; correct them; return the columns left."""
            detections = [pool[c] for c in columns]
            noise = [self._measurement(d).covariance for d in detections] if cfg.gate_on_innovation else None
            unseen = [t - self._entries[r].last_seen_t for r in rows]
            cost = association_cost(
                [predicted[r] for r in rows], detections, cfg.gate, cfg.kind, noise, unseen
            )
            if confirming:  # a tentative track counts hits at its class's birth confidence only
                floor = np.array([self._birth_confidence(self._entries[r].class_name) for r in rows])
                weak = np.array([d.confidence for d in detections])[None, :] < floor[:, None]
                cost = np.where(weak, np.inf, cost)
            result = assign(cost)
            for sub_row, sub_col in result.matches:
                matched.add(rows[sub_row])
                self._correct(self._entries[rows[sub_row]], pool[columns[sub_col]], t)
            return [columns[c] for c in result.unmatched_cols]

        # ByteTrack order: established tracks take the high, then the low detections; tentative
        # tracks only compete for the high ones left; the high ones still left start tracks
        high_left = match(established, high, list(range(len(high))))
        match([row for row in established if row not in matched], low, list(range(len(low))))
        high_left = match(tentative, high, high_left, confirming=True)
        if cfg.keypoint_updates and keypoints:
            measured = None if cfg.keypoint_updates_measured else matched
            matched |= self._keypoint_updates(keypoints, t, established, measured)

        self._entries = [e for row, e in enumerate(self._entries) if row in matched or self._miss(e, t)]
        born = [
            self._birth(high[col], t, confirmed=first_step and self._confirms_at_start(high[col].class_name))
            for col in high_left
            if high[col].confidence >= self._birth_confidence(high[col].class_name)
        ]
        if cfg.footprint_rules:
            born = self._one_airframe_one_track(born)
        self._entries += born
        for entry in self._entries:
            entry.observe()
        if cfg.footprint_rules:
            self._merge_overlapping()

        reported = [
            self._snapshot(entry).to_pose()
            for entry in self._entries
            if cfg.report_tentative or entry.state != "tentative"
        ]
        return reported

    def apply_correction(self, correction: Correction, t: float) -> bool:
        """Take an operator's correction from the board at time ``t`` [s] as a strong measurement
        that the next frames do not overwrite (:mod:`patriot.tracking.corrections`). Returns False,
        changing nothing, when it names a track this tracker does not have."""
        entries = {entry.id: entry for entry in self._entries}
        memory = self.corrections
        if correction.action == "place" and correction.asset_id not in entries:
            pose = memory.operator_pose(correction, correction.class_name)
            entry = self._birth(pose, t, confirmed=True)
            entry.id = correction.asset_id  # named by the board, not numbered: give the number back
            self._next_number -= 1
            if correction.side_number:
                entry.side_number = correction.side_number
            self._entries.append(entry)
            memory.placed_track(correction, pose)
        elif correction.action == "move" and correction.asset_id in entries:
            entry = entries[correction.asset_id]
            before = self._snapshot(entry).to_pose()
            pose = memory.operator_pose(correction, entry.class_name)
            entry.filter = self._new_filter(pose)
            entry.last_seen_t, entry.state = t, "confirmed"
            memory.moved_track(correction, before, pose, t)
        elif correction.action == "remove" and correction.asset_id in entries:
            entry = entries[correction.asset_id]
            memory.deleted_track(correction, self._snapshot(entry).to_pose(), entry, t)
            self._entries.remove(entry)
        elif correction.action == "merge" and {correction.asset_id, correction.merged_id} <= entries.keys():
            kept, merged = entries[correction.asset_id], entries[correction.merged_id]
            kept.hits += merged.hits
            kept.last_seen_t = max(kept.last_seen_t, merged.last_seen_t)
            memory.deleted_track(correction, self._snapshot(merged).to_pose(), merged, t)
            self._entries.remove(merged)
        elif correction.action == "undo":
            lifted, placed, restored = memory.undo(correction.undoes)
            if not lifted:
                return False
            self._entries = [entry for entry in self._entries if entry.id != placed]
            if isinstance(restored, _TrackEntry) and restored.id not in entries:
                self._entries.append(restored)
        else:
            return False
        return True

    def _keypoint_updates(
        self, keypoints: list[KeypointMeasurement], t: float, rows: list[int], measured: set[int] | None
    ) -> set[int]:
        """Update the established aircraft tracks ``rows`` (less ``measured`` ones, when given)
        from the unsolved ``keypoints`` they gate with; return the rows updated."""
        cfg = self.config
        aircraft = set(aircraft_classes())
        candidates = []
        for row in rows:
            entry = self._entries[row]
            if (measured is not None and row in measured) or not entry.filter.has_yaw:
                continue
            if entry.class_name not in aircraft:
                continue
            wings = entry.belief.best_wings()
            model = load_aircraft(entry.class_name).points(wings[0] if wings is not None else "spread")
            unseen = t - entry.last_seen_t
            covariance = gate_covariance(
                entry.filter.covariance, unseen, cfg.gate_speed_mps, cfg.gate_yaw_rate_dps
            )
            candidates.append(TrackPrediction(row, entry.filter.mean, covariance, model))
        usable = [m for m in keypoints if m.class_name in aircraft]
        if not candidates or not usable:
            return set()
        models = {c.index: c.model_points for c in candidates}
        updated = set()
        for row, taken in associate_keypoints(candidates, usable, cfg.keypoint_gate_false_alarm).items():
            entry = self._entries[row]
            chosen = [usable[i] for i in taken]
            entry.filter.update_projection(projection_measurement(chosen, models[row]))
            confidence = float(np.mean([m.confidence for m in chosen]))
            entry.hits += 1
            entry.last_seen_t = t
            alpha = cfg.confidence_smoothing
            entry.confidence = alpha * confidence + (1.0 - alpha) * entry.confidence
            if entry.state == "coasting":
                entry.state = "confirmed"
            updated.add(row)
        return updated

    # --- lifecycle ---------------------------------------------------------------------------
    def _checked(self, detection: DeckPose, index: int) -> DeckPose:
        """Reject unusable detections in one line; drop the heading of position-only classes; keep
        a heading axis aside (``axis_deg``) for :meth:`_correct`."""
        values = [detection.x, detection.y, detection.confidence]
        if detection.yaw_deg is not None:
            values.append(detection.yaw_deg)
        if not all(math.isfinite(float(v)) for v in values):
            raise PatriotError(f"tracker: detection {index} ({detection.id!r}) has a non-finite value")
        if detection.yaw_axis and detection.yaw_deg is not None:
            return replace(detection, yaw_deg=None, axis_deg=float(detection.yaw_deg))
        if detection.class_name in self.config.position_only_classes and detection.yaw_deg is not None:
            return replace(detection, yaw_deg=None, type_evidence=None)
        return detection

    def _new_filter(self, detection: DeckPose) -> PoseFilter:
        """A filter started at ``detection``: the factory given, else the ``aircraft_motion`` model
        for an aircraft with a heading and the constant-velocity filter for everything else."""
        first = self._measurement(detection)
        if self.filter_factory is not None:
            return self.filter_factory(first, self.config.filter)
        cfg = self.config
        model = "constant_velocity"
        if first.yaw_rad is not None and cfg.kind(detection.class_name) == "aircraft":
            model = cfg.aircraft_motion
        return MOTION_MODELS[model](first, cfg.filter)

    def _measurement(self, detection: DeckPose) -> PoseMeasurement:
        cfg = self.config
        cov = pose_covariance(detection, cfg.default_position_sigma_m, cfg.default_yaw_sigma_deg)
        yaw = None if detection.yaw_deg is None else math.radians(detection.yaw_deg)
        return PoseMeasurement(detection.x, detection.y, yaw, np.where(np.isfinite(cov), cov, 0.0))

    def _birth(self, detection: DeckPose, t: float, confirmed: bool) -> _TrackEntry:
        serial = self._next_number
        self._next_number += 1
        entry = _TrackEntry(
            id=f"{self.config.id_prefix}{serial:03d}",
            serial=serial,
            filter=self._new_filter(detection),
            born_t=t,
            last_seen_t=t,
            confidence=float(detection.confidence),
            belief=TypeBelief.start(detection.class_name, self.config.type_belief),
        )
        entry.take(detection)
        entry.observe()
        if confirmed or self._confirm_rule(entry.class_name)[0] <= 1:
            entry.state = "confirmed"
        return entry

    def _confirm_rule(self, class_name: str) -> tuple[int, int]:
        """(confirm_hits, confirm_window) of a class's tracks."""
        rule = self.config.lifecycles.get(class_name)
        return (
            (rule.confirm_hits, rule.confirm_window)
            if rule
            else (self.config.confirm_hits, self.config.confirm_window)
        )

    def _birth_confidence(self, class_name: str) -> float:
        rule = self.config.lifecycles.get(class_name)
        return rule.birth_confidence if rule else self.config.high_confidence

    def _confirms_at_start(self, class_name: str) -> bool:
        rule = self.config.lifecycles.get(class_name)
        return self.config.confirm_at_start and (rule is None or rule.confirm_at_start)

    def _correct(self, entry: _TrackEntry, detection: DeckPose, t: float) -> None:
        cfg = self.config
        if detection.axis_deg is not None and detection.class_name not in cfg.position_only_classes:
            axis = math.radians(detection.axis_deg)
            heading = heading_from_axis(axis, entry.filter, cfg.axis_min_speed_mps)
            if heading is not None:
                detection = replace(detection, yaw_deg=math.degrees(heading))
        entry.filter.update(self._measurement(detection))
        entry.take(detection)
        entry.hits += 1
        entry.last_seen_t = t
        alpha = cfg.confidence_smoothing
        entry.confidence = alpha * float(detection.confidence) + (1.0 - alpha) * entry.confidence
        confirm_hits = self._confirm_rule(entry.class_name)[0]
        if entry.state == "coasting" or (entry.state == "tentative" and entry.hits >= confirm_hits):
            entry.state = "confirmed"

    def _miss(self, entry: _TrackEntry, t: float) -> bool:
        """Apply a missed step to ``entry``; return False when the track is to be deleted."""
        cfg = self.config
        if entry.state == "tentative":
            confirm_hits, confirm_window = self._confirm_rule(entry.class_name)
            steps_left = confirm_window - entry.steps
            return entry.hits + steps_left >= confirm_hits
        entry.state = "coasting"
        rule = cfg.lifecycles.get(entry.class_name)
        if rule is not None and t - entry.last_seen_t > rule.max_coast_s:
            return False
        if entry.filter.stationary:
            return t - entry.last_seen_t <= cfg.max_coast_stationary_s
        return (
            t - entry.last_seen_t <= cfg.max_coast_s
            and position_sigma_m(entry.filter.covariance) <= cfg.max_coast_sigma_m
        )

    # --- one airframe, one aircraft ----------------------------------------------------------
    def _footprint(self, entry: _TrackEntry) -> Footprint | None:
        """The track's aircraft footprint at its filtered pose (None: no aircraft, no heading)."""
        if not entry.filter.has_yaw:
            return None
        wings = entry.belief.best_wings()
        mean = entry.filter.mean
        return aircraft_footprint(
            entry.class_name, None if wings is None else wings[0], mean[0], mean[1], math.degrees(mean[2])
        )

    def _one_airframe_one_track(self, born: list[_TrackEntry]) -> list[_TrackEntry]:
        """Drop the newborn and tentative aircraft tracks that lie inside the footprint of an
        aircraft measured this step (a confirmed track, or a newborn taken before them: the more
        confident first), handing their evidence to it; return the newborns kept."""
        aircraft = set(aircraft_classes())
        covering = [e for e in self._entries if e.state == "confirmed" and e.last_seen_t == self._t]
        footprints = [(e, f) for e in covering if (f := self._footprint(e)) is not None]
        dropped: set[int] = set()
        newborn = {e.serial for e in born}
        tentative = [e for e in self._entries if e.state == "tentative"]
        for entry in sorted(tentative, key=lambda e: -e.confidence) + sorted(
            born, key=lambda e: -e.confidence
        ):
            x, y = entry.filter.mean[:2]
            host = next((e for e, f in footprints if f.contains(x, y)), None)
            if entry.class_name in aircraft and host is not None:
                evidence, wings = (
                    entry.observed if entry.serial in newborn else (entry.evidence, entry.wings_seen)
                )
                host.evidence += evidence
                host.wings_seen += wings
                dropped.add(entry.serial)
            elif entry.serial in newborn and (footprint := self._footprint(entry)) is not None:
                footprints.append((entry, footprint))
        self._entries = [e for e in self._entries if e.serial not in dropped]
        return [e for e in born if e.serial not in dropped]

    def _merge_overlapping(self) -> None:
        """Merge established aircraft tracks whose footprints overlapped for ``merge_after_steps``
        steps in a row (:meth:`_merge`)."""
        cfg = self.config
        established = [(e, f) for e in self._entries if e.state != "tentative" and (f := self._footprint(e))]
        established.sort(key=lambda item: item[0].serial)
        counts: dict[tuple[int, int], int] = {}
        for i, (older, a) in enumerate(established):
            for younger, b in established[i + 1 :]:
                reach = math.hypot(a.length, a.width) / 2 + math.hypot(b.length, b.width) / 2
                if math.hypot(a.x - b.x, a.y - b.y) < reach and footprint_overlap(a, b) >= cfg.merge_overlap:
                    pair = (older.serial, younger.serial)
                    counts[pair] = self._overlap_steps.get(pair, 0) + 1
        self._overlap_steps = counts
        gone: set[int] = set()
        by_serial = {e.serial: e for e in self._entries}
        for (older, younger), steps in sorted(counts.items()):
            if steps >= cfg.merge_after_steps and not {older, younger} & gone:
                self._merge(by_serial[older], by_serial[younger])
                gone.add(younger)
        if gone:
            self._entries = [e for e in self._entries if e.serial not in gone]
            self._overlap_steps = {pair: n for pair, n in counts.items() if not set(pair) & gone}

    @staticmethod
    def _merge(keep: _TrackEntry, other: _TrackEntry) -> None:
        """``other`` (the younger) into ``keep``: its belief is absorbed; the filter of the one
        measured last (the older's on a tie) goes on under the older id."""
        keep.belief.absorb(other.belief)
        if other.last_seen_t > keep.last_seen_t:
            keep.filter, keep.last_seen_t, keep.state = other.filter, other.last_seen_t, other.state
        keep.hits = max(keep.hits, other.hits)
        keep.confidence = max(keep.confidence, other.confidence)

    def _snapshot(self, entry: _TrackEntry) -> Track:
        cfg = self.config
        t = self._t if self._t is not None else entry.born_t
        mean = entry.filter.mean
        velocity = entry.filter.velocity
        unseen_s = t - entry.last_seen_t
        half_life = cfg.coast_confidence_half_life_s
        fade = 0.5 ** (unseen_s / half_life) if half_life > 0 else 1.0
        class_name, type_probability = entry.belief.best()
        wings = entry.belief.best_wings()
        return Track(
            id=entry.id,
            class_name=class_name,
            state=entry.state,
            t=t,
            x=float(mean[0]),
            y=float(mean[1]),
            yaw_deg=wrap_deg(math.degrees(mean[2])) if entry.filter.has_yaw else None,
            velocity=np.array([velocity[0], velocity[1], math.degrees(velocity[2])]),
            covariance=entry.filter.covariance,
            confidence=float(entry.confidence * fade),
            born_t=entry.born_t,
            last_seen_t=entry.last_seen_t,
            hits=entry.hits,
            stationary=entry.filter.stationary,
            side_number=entry.side_number,
            wings=None if wings is None else wings[0],
            type_confidence=type_probability if len(entry.belief.types) > 1 else None,
            wings_confidence=None if wings is None else wings[1],
        )
