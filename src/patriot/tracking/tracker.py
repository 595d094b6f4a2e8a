"""The deck tracker: fused poses per time step → tracks with stable ids, through occlusion.

Each :meth:`DeckTracker.update` call (one time step):

1. predicts every track to ``t`` with its filter (:mod:`patriot.tracking.filters`);
2. drops detections under ``low_confidence``; splits the rest at ``high_confidence``; a detection
   whose keypoints no aircraft type explains (``TypeEvidence.unexplained``,
   :mod:`patriot.pipelines.solving`) is a low-confidence one whatever its confidence;
3. first pass: confirmed and coasting tracks ↔ high-confidence detections (Hungarian, gated,
   :mod:`patriot.tracking.association`);
4. second pass (ByteTrack, Zhang et al. 2022): those tracks left unmatched ↔ low-confidence
   detections, so a poorly seen aircraft keeps its track, while a low-confidence detection alone
   never starts one;
5. tentative tracks ↔ the high-confidence detections left (a tentative track's distance gate
   grows with the fastest an asset moves, ``tentative_speed_mps``: its velocity is a guess);
   each one still left starts a tentative track;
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
   Classes with a :class:`~patriot.tracking.lifecycle.Lifecycle` of their own (``lifecycles``;
   people by default, :data:`~patriot.tracking.lifecycle.PERSON_LIFECYCLE`) are born, confirmed and deleted by it instead: a shadow or a deck
   marking that a detector reports now and then starts no person track; such a rule may confirm
   by the detections' birth evidence (``DeckPose.birth_evidence``, summed over the last steps)
   rather than by hits alone.
   A track confirmed this step that a moving track, coasting since it lost its aircraft, could
   have become continues that track (``continue_lost``, :mod:`patriot.tracking.continuation`).

Measurement noise is each detection's ``covariance`` when it has one, else ``sigma / confidence``
(``default_*_sigma``). Classes in ``position_only_classes`` (people) are tracked by position alone.
A vehicle detection's heading is taken as an axis (yaw modulo 180°) and associated by position;
once matched, the track's front evidence (:mod:`patriot.tracking.vehicle_front`, ``front``) turns
the axis into a heading or leaves the measurement of position only: the direction of travel names
the front of a moving vehicle (and overrides a front named before), a front the outline fit named
(``yaw_axis`` False) is taken only by a vehicle that has never moved and only once the evidence
of the steps for that end leads the other's, and a track that has a heading keeps its end (a vehicle does not turn by 180° between
two steps), so one step's wrongly named front neither turns the track round nor, failing the
heading gate, starts a second one. A vehicle moves along its body: a moving vehicle's detection
without an axis takes its direction of travel as one, and once travel has named a vehicle's
front its track goes on with the unicycle filter (``vehicle_motion``,
:mod:`patriot.tracking.kinematic`), whose heading follows the path through a turn between
detections that carry none; parked, it holds the heading it had.
A detection associates with a track of the same ``kind`` (default :func:`patriot.assets.asset_kind`:
every aircraft type is one kind, as in the fusion): a detector that calls an F/A-18 an E-2 in one
camera or frame does not start a second track. A track's class and wing state are the argmax of its
belief (:mod:`patriot.tracking.type_belief`), updated each measured step from its detections'
classes and, where the solver fitted several types (``DeckPose.type_evidence``), how well each
fitted; the tracks report ``type_confidence`` and ``wings_confidence``, and a track unsure of its
type asks the solver, through :meth:`DeckTracker.predictions`, to fit its rivals too.

One airframe is one aircraft (``footprint_rules``, :mod:`patriot.tracking.one_airframe`): an aircraft
detection left to start a track, and a tentative aircraft track, inside the footprint of an
aircraft track measured this step (its type's length × span at its pose) are taken for a second
detection of that aircraft: no track is born (its type evidence goes to the aircraft's track).
Two established aircraft tracks whose footprints share at least ``merge_overlap`` of the smaller
one for ``merge_after_steps`` steps in a row are merged into the older (its id stays).

The rules are a :class:`~patriot.tracking.tracker_config.TrackerConfig`; each track is a
:class:`~patriot.tracking.track_entry.TrackEntry` (filter, type belief, lifecycle counters), which
reports itself as a :class:`patriot.records.Track`.

Example::

    tracker = DeckTracker(TrackerConfig(max_coast_s=8.0))
    for record in fused_records:                      # PosesRecord per frame
        tracked = tracker.update(record.t, record.assets)
        out.append(PosesRecord(record.frame, record.t, None, tracked))
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
from scipy.special import logit

from patriot.assets import aircraft_classes, load_aircraft, vehicle_classes
from patriot.errors import PatriotError
from patriot.records import DeckPose, Track
from patriot.tracking.association import assign, association_cost, position_sigma_m
from patriot.tracking.continuation import continue_lost_tracks
from patriot.tracking.corrections import Correction, CorrectionMemory
from patriot.tracking.filters import ConstantVelocityPoseFilter, PoseFilter
from patriot.tracking.fusion import pose_covariance
from patriot.tracking.keypoint_measurement import KeypointMeasurement
from patriot.tracking.keypoint_update import (
    TrackPrediction,
    associate_keypoints,
    gate_covariance,
    projection_measurement,
)
from patriot.tracking.kinematic import KinematicPoseFilter
from patriot.tracking.measurements import PoseMeasurement
from patriot.tracking.one_airframe import OverlapHistory, drop_second_sightings
from patriot.tracking.track_entry import TrackEntry
from patriot.tracking.tracker_config import MOTION_MODELS, FilterFactory, MotionModel, TrackerConfig
from patriot.tracking.type_belief import TypeBelief
from patriot.tracking.vehicle_front import VehicleFront

__all__ = ["MOTION_MODELS", "DeckTracker", "FilterFactory", "TrackerConfig", "position_sigma_m"]


def unexplained(detection: DeckPose) -> bool:
    """Whether the solver found that no aircraft type explains the detection's keypoints."""
    return detection.type_evidence is not None and detection.type_evidence.unexplained


class DeckTracker:
    """Multi-asset tracker on the deck plane (module doc). ``update`` once per time step."""

    def __init__(
        self, config: TrackerConfig | None = None, filter_factory: FilterFactory | None = None
    ) -> None:
        self.config = config or TrackerConfig()
        self.filter_factory: FilterFactory | None = filter_factory
        self._entries: list[TrackEntry] = []
        self._next_number = 1
        self._t: float | None = None
        self._overlaps = OverlapHistory()
        self.corrections = CorrectionMemory()
        self._vehicles = frozenset(vehicle_classes())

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
        high = [d for d in checked if d.confidence >= cfg.high_confidence and not unexplained(d)]
        low = [
            d
            for d in checked
            if cfg.low_confidence <= d.confidence and (d.confidence < cfg.high_confidence or unexplained(d))
        ]

        predicted = [self._snapshot(entry).to_pose() for entry in self._entries]
        established = [row for row, entry in enumerate(self._entries) if entry.state != "tentative"]
        tentative = [row for row, entry in enumerate(self._entries) if entry.state == "tentative"]
        for row in tentative:  # a tentative track's velocity is a guess: no gate growth from it
            predicted[row].covariance = None
        matched: set[int] = set()
        was_tentative = {self._entries[row].serial for row in tentative}

        def match(
            rows: list[int], pool: list[DeckPose], columns: list[int], confirming: bool = False
        ) -> list[int]:
            """Assign ``pool[columns]`` to the tracks ``rows``; correct them; return the columns left."""
            detections = [pool[c] for c in columns]
            noise = [self._measurement(d).covariance for d in detections] if cfg.gate_on_innovation else None
            unseen = [t - self._entries[r].last_seen_t for r in rows]
            gate = cfg.tentative_gate if confirming else cfg.gate
            cost = association_cost([predicted[r] for r in rows], detections, gate, cfg.kind, noise, unseen)
            if confirming:  # a tentative track counts hits at its class's birth confidence only
                floor = np.array([cfg.birth_confidence(self._entries[r].class_name) for r in rows])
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
        if cfg.continue_lost:
            confirmed_now = {
                e.serial
                for e in self._entries
                if e.serial in was_tentative
                and e.state == "confirmed"
                and e.class_name not in cfg.position_only_classes
            }
            self._entries = continue_lost_tracks(
                self._entries, confirmed_now, t, cfg.gate_m, cfg.tentative_speed_mps, cfg.kind
            )
        born = [
            self._birth(high[col], t, confirmed=first_step and cfg.confirms_at_start(high[col].class_name))
            for col in high_left
            if high[col].confidence >= cfg.birth_confidence(high[col].class_name)
        ]
        if cfg.footprint_rules:
            self._entries, born = drop_second_sightings(self._entries, born, t)
        self._entries += born
        for entry in self._entries:
            entry.observe()
        if cfg.footprint_rules:
            self._entries = self._overlaps.merge_overlapping(
                self._entries, cfg.merge_overlap, cfg.merge_after_steps
            )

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
            if isinstance(restored, TrackEntry) and restored.id not in entries:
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
            entry.seen(t)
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
        if detection.yaw_deg is not None and (detection.yaw_axis or detection.class_name in self._vehicles):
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
        model: MotionModel = "constant_velocity"
        if first.yaw_rad is not None and cfg.kind(detection.class_name) == "aircraft":
            model = cfg.aircraft_motion
        return MOTION_MODELS[model](first, cfg.filter)

    def _measurement(self, detection: DeckPose) -> PoseMeasurement:
        cfg = self.config
        cov = pose_covariance(detection, cfg.default_position_sigma_m, cfg.default_yaw_sigma_deg)
        yaw = None if detection.yaw_deg is None else math.radians(detection.yaw_deg)
        return PoseMeasurement(detection.x, detection.y, yaw, np.where(np.isfinite(cov), cov, 0.0))

    def _birth(self, detection: DeckPose, t: float, confirmed: bool) -> TrackEntry:
        serial = self._next_number
        self._next_number += 1
        front = VehicleFront()
        entry = TrackEntry(
            id=f"{self.config.id_prefix}{serial:03d}",
            serial=serial,
            filter=self._new_filter(self._first_front(detection, front)),
            born_t=t,
            last_seen_t=t,
            confidence=float(detection.confidence),
            belief=TypeBelief.start(detection.class_name, self.config.type_belief),
            front=front,
        )
        entry.seen(t, (float(detection.x), float(detection.y)))
        entry.take(detection)
        entry.observe()
        entry.birth_nats.append(birth_nats(detection))
        if confirmed or self._confirms(entry):
            entry.state = "confirmed"
        return entry

    def _confirms(self, entry: TrackEntry) -> bool:
        """Whether a tentative track has what its class's rule asks to be confirmed: its hits or,
        where the rule goes by birth evidence (:class:`Lifecycle`'s ``confirm_evidence``), the hits
        whose evidence favours a person, or the evidence of its last steps."""
        cfg = self.config
        confirm_hits, confirm_window = cfg.confirm_rule(entry.class_name)
        rule = cfg.lifecycle(entry.class_name)
        if rule is None or rule.confirm_evidence is None:
            return entry.hits >= confirm_hits
        window = entry.birth_nats[-confirm_window:]
        if sum(1 for nats in window if nats > 0.0) >= confirm_hits:
            return True
        return entry.hits >= rule.evidence_hits and sum(window) >= rule.confirm_evidence

    def _first_front(self, detection: DeckPose, front: VehicleFront) -> DeckPose:
        """A new vehicle track's first detection (its heading kept aside as ``axis_deg`` by
        :meth:`_checked`) with the heading ``front`` gives it from that one step (none unless a
        single step's named front suffices: ``front.named_evidence``)."""
        if detection.axis_deg is None or detection.class_name in self.config.position_only_classes:
            return detection
        decision = front.decide(
            math.radians(detection.axis_deg),
            not detection.yaw_axis,
            detection.front_evidence,
            None,
            (0.0, 0.0),
            False,
            self.config.front,
            (float(detection.x), float(detection.y)),
        )
        if decision.heading_rad is None:
            return detection
        return replace(detection, yaw_deg=math.degrees(decision.heading_rad))

    def _travel_axis(self, entry: TrackEntry, detection: DeckPose) -> DeckPose:
        """A vehicle detection without an axis given the track's direction of travel as one, σ
        ``front.travel_sigma_deg``, where the track moves (:meth:`VehicleFront.travel_axis`: a
        vehicle moves along its body); other detections as given, and those of a track on the
        unicycle filter (its heading already is its travel: :meth:`_follow_travel`)."""
        cfg = self.config
        track = entry.filter
        if (
            detection.axis_deg is not None
            or detection.class_name not in self._vehicles
            or detection.class_name in cfg.position_only_classes
            or isinstance(track, KinematicPoseFilter)
        ):
            return detection
        vx, vy = (float(v) for v in track.velocity[:2])
        axis = entry.front.travel_axis(
            (vx, vy), track.stationary, (float(detection.x), float(detection.y)), cfg.front
        )
        if axis is None:
            return detection
        covariance = pose_covariance(detection, cfg.default_position_sigma_m, cfg.default_yaw_sigma_deg)
        covariance[2, :] = covariance[:, 2] = 0.0
        covariance[2, 2] = math.radians(cfg.front.travel_sigma_deg) ** 2
        return replace(
            detection, axis_deg=math.degrees(axis), yaw_axis=True, front_evidence=None, covariance=covariance
        )

    def _follow_travel(self, entry: TrackEntry, detection: DeckPose) -> None:
        """A vehicle track whose travel has named its front, on the constant-velocity filter, goes
        on with the ``vehicle_motion`` filter (:meth:`KinematicPoseFilter.continued_from`: its
        heading is its direction of travel from then on, also between detections without one)."""
        cfg = self.config
        track = entry.filter
        if (
            cfg.vehicle_motion != "kinematic"
            or self.filter_factory is not None
            or detection.class_name not in self._vehicles
            or entry.front.source != "travel"
            or type(track) is not ConstantVelocityPoseFilter
            or not track.has_yaw
            or track.stationary
        ):
            return
        entry.filter = KinematicPoseFilter.continued_from(track)

    def _correct(self, entry: TrackEntry, detection: DeckPose, t: float) -> None:
        cfg = self.config
        detection = self._travel_axis(entry, detection)
        if detection.axis_deg is not None and detection.class_name not in cfg.position_only_classes:
            track = entry.filter
            vx, vy = (float(v) for v in track.velocity[:2])
            decision = entry.front.decide(
                math.radians(detection.axis_deg),
                not detection.yaw_axis,
                detection.front_evidence,
                float(track.mean[2]) if track.has_yaw else None,
                (vx, vy),
                track.stationary,
                cfg.front,
                (float(detection.x), float(detection.y)),
            )
            if decision.turn_round:
                track.turn_round()
            if decision.heading_rad is not None:
                detection = replace(detection, yaw_deg=math.degrees(decision.heading_rad))
        entry.filter.update(self._measurement(detection))
        self._follow_travel(entry, detection)
        entry.take(detection)
        entry.hits += 1
        entry.seen(t, (float(detection.x), float(detection.y)))
        alpha = cfg.confidence_smoothing
        entry.confidence = alpha * float(detection.confidence) + (1.0 - alpha) * entry.confidence
        if entry.state == "tentative":
            entry.birth_nats.append(birth_nats(detection))
        if entry.state == "coasting" or (entry.state == "tentative" and self._confirms(entry)):
            entry.state = "confirmed"

    def _miss(self, entry: TrackEntry, t: float) -> bool:
        """Apply a missed step to ``entry``; return False when the track is to be deleted."""
        cfg = self.config
        if entry.state == "tentative":
            entry.birth_nats.append(0.0)
            confirm_hits, confirm_window = cfg.confirm_rule(entry.class_name)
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

    def _snapshot(self, entry: TrackEntry) -> Track:
        t = self._t if self._t is not None else entry.born_t
        return entry.snapshot(t, self.config.coast_confidence_half_life_s)


def birth_nats(detection: DeckPose) -> float:
    """A detection's birth evidence, nats: its ``birth_evidence``, else ``logit`` of its
    confidence (SciPy's ``special.logit``, the confidence clipped to [1e-3, 1 − 1e-3])."""
    if detection.birth_evidence is not None:
        return float(detection.birth_evidence)
    return float(logit(min(max(float(detection.confidence), 1e-3), 1.0 - 1e-3)))
