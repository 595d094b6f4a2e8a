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
6. lifecycle: a tentative track is confirmed after ``confirm_hits`` hits within its first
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

Measurement noise is each detection's ``covariance`` when it has one, else ``sigma / confidence``
(``default_*_sigma``). Classes in ``position_only_classes`` (people) are tracked by position alone.
A detection associates with a track of the same ``kind`` (default :func:`patriot.assets.asset_kind`:
every aircraft type is one kind, as in the fusion): a detector that calls an F/A-18 an E-2 in one
camera or frame does not start a second track; a track's class is the one its detections voted
for most (summed confidences).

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
from dataclasses import dataclass, field, fields

import numpy as np

from patriot.assets import asset_kind
from patriot.errors import PatriotError
from patriot.records import DeckPose, Track, wrap_deg
from patriot.tracking.association import Gate, assign, association_cost, position_sigma_m
from patriot.tracking.corrections import Correction, CorrectionMemory
from patriot.tracking.filters import ConstantVelocityPoseFilter, FilterConfig, PoseFilter, PoseMeasurement
from patriot.tracking.fusion import pose_covariance

FilterFactory = Callable[[PoseMeasurement, FilterConfig], PoseFilter]


@dataclass
class TrackerConfig:
    """Every rule of :class:`DeckTracker`; distances in metres, angles in degrees, times in seconds.

    ``confirm_hits`` / ``confirm_window`` are counted in update steps (frames).
    ``gate_speed_mps`` / ``gate_yaw_rate_dps``: the gates' growth per second a track goes
    unmeasured (:mod:`patriot.tracking.association`), what an asset can do that the motion model
    does not predict: a deck taxi speed (≈ 10 kt) and a taxiing turn rate.
    ``confirm_at_start``: tracks born at the very first step are confirmed at once (as ByteTrack
    does), so the assets on deck when tracking starts are reported from the first frame.
    ``report_tentative``: also report tentative tracks (``extra["state"] == "tentative"``).
    ``gate_on_innovation``: the distance gate grows with the detection's measurement covariance as
    well as the track's (:mod:`patriot.tracking.association`). Off, a track known to a metre gates
    out detections known to several (the built-in scenario's network-only ``encdec``, σ ≈ 4.5 m:
    the track fell behind an aircraft that sped up, and each detection it missed started a false
    one; ``references/tracker_replay.py``).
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
    kind: Callable[[str], str] = asset_kind
    default_position_sigma_m: float = 0.5
    default_yaw_sigma_deg: float = 2.0
    confidence_smoothing: float = 0.3
    coast_confidence_half_life_s: float = 2.0
    id_prefix: str = "T"
    filter: FilterConfig = field(default_factory=FilterConfig)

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
    """The tracker's own bookkeeping for one track (the public snapshot is :class:`Track`)."""

    id: str
    filter: PoseFilter
    born_t: float
    last_seen_t: float
    confidence: float
    state: str = "tentative"
    hits: int = 1
    steps: int = 1
    attributes: dict[str, object] = field(default_factory=dict)
    class_votes: dict[str, float] = field(default_factory=dict)  # class → summed confidence

    @property
    def class_name(self) -> str:
        """The track's class: the one its detections voted for most."""
        return max(self.class_votes, key=lambda name: (self.class_votes[name], name))

    def vote(self, class_name: str, confidence: float) -> None:
        """Add a detection's class at its confidence."""
        self.class_votes[class_name] = self.class_votes.get(class_name, 0.0) + max(confidence, 1e-6)


CARRIED_FIELDS = ("wings",)  # detection extras a track keeps and reports (last measured value)


def _carried(detection: DeckPose) -> dict[str, object]:
    return {k: detection.extra[k] for k in CARRIED_FIELDS if k in detection.extra}


def _default_filter_factory(first: PoseMeasurement, config: FilterConfig) -> PoseFilter:
    return ConstantVelocityPoseFilter(first, config)


class DeckTracker:
    """Multi-asset tracker on the deck plane (module doc). ``update`` once per time step."""

    def __init__(
        self, config: TrackerConfig | None = None, filter_factory: FilterFactory | None = None
    ) -> None:
        self.config = config or TrackerConfig()
        self.filter_factory: FilterFactory = filter_factory or _default_filter_factory
        self._entries: list[_TrackEntry] = []
        self._next_number = 1
        self._t: float | None = None
        self.corrections = CorrectionMemory()

    @property
    def tracks(self) -> list[Track]:
        """Snapshots of every live track (tentative ones included), in order of their ids."""
        return [self._snapshot(entry) for entry in self._entries]

    def predictions(self, t: float) -> list[DeckPose]:
        """Where the confirmed and coasting tracks are expected at time ``t`` [s] (the filters'
        predictions; the tracker itself is not changed): one :class:`DeckPose` each, as ``update``
        reports them. Empty before the first update."""
        if self._t is None:
            return []
        dt = max(0.0, float(t) - self._t)
        out = []
        for entry in self._entries:
            if entry.state == "tentative":
                continue
            ahead = copy.deepcopy(entry)
            ahead.filter.predict(dt)
            out.append(self._snapshot(ahead).to_pose())
        return out

    def update(self, t: float, detections: list[DeckPose]) -> list[DeckPose]:
        """Advance to time ``t`` [s] with this step's (fused) detections; return the reported tracks.

        Returns one :class:`DeckPose` per confirmed or coasting track (and tentative ones when
        ``report_tentative``): id = track id, filtered pose, covariance, and ``extra`` with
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

        def match(rows: list[int], pool: list[DeckPose], columns: list[int]) -> list[int]:
            """Assign ``pool[columns]`` to the tracks ``rows``; correct them; return the columns left."""
            detections = [pool[c] for c in columns]
            noise = [self._measurement(d).covariance for d in detections] if cfg.gate_on_innovation else None
            unseen = [t - self._entries[r].last_seen_t for r in rows]
            cost = association_cost(
                [predicted[r] for r in rows], detections, cfg.gate, cfg.kind, noise, unseen
            )
            result = assign(cost)
            for sub_row, sub_col in result.matches:
                matched.add(rows[sub_row])
                self._correct(self._entries[rows[sub_row]], pool[columns[sub_col]], t)
            return [columns[c] for c in result.unmatched_cols]

        # ByteTrack order: established tracks take the high, then the low detections; tentative
        # tracks only compete for the high ones left; the high ones still left start tracks
        high_left = match(established, high, list(range(len(high))))
        match([row for row in established if row not in matched], low, list(range(len(low))))
        high_left = match(tentative, high, high_left)

        self._entries = [e for row, e in enumerate(self._entries) if row in matched or self._miss(e, t)]
        confirm_now = first_step and cfg.confirm_at_start
        self._entries += [self._birth(high[col], t, confirmed=confirm_now) for col in high_left]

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
                entry.attributes["side_number"] = correction.side_number
            self._entries.append(entry)
            memory.placed_track(correction, pose)
        elif correction.action == "move" and correction.asset_id in entries:
            entry = entries[correction.asset_id]
            before = self._snapshot(entry).to_pose()
            pose = memory.operator_pose(correction, entry.class_name)
            entry.filter = self.filter_factory(self._measurement(pose), self.config.filter)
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

    # --- lifecycle ---------------------------------------------------------------------------
    def _checked(self, detection: DeckPose, index: int) -> DeckPose:
        """Reject unusable detections in one line; drop the heading of position-only classes."""
        values = [detection.x, detection.y, detection.confidence]
        if detection.yaw_deg is not None:
            values.append(detection.yaw_deg)
        if not all(math.isfinite(float(v)) for v in values):
            raise PatriotError(f"tracker: detection {index} ({detection.id!r}) has a non-finite value")
        if detection.class_name in self.config.position_only_classes and detection.yaw_deg is not None:
            return DeckPose(
                detection.id, detection.class_name, detection.x, detection.y, None,
                detection.confidence, detection.covariance, dict(detection.extra),
            )  # fmt: skip
        return detection

    def _measurement(self, detection: DeckPose) -> PoseMeasurement:
        cfg = self.config
        cov = pose_covariance(detection, cfg.default_position_sigma_m, cfg.default_yaw_sigma_deg)
        yaw = None if detection.yaw_deg is None else math.radians(detection.yaw_deg)
        return PoseMeasurement(detection.x, detection.y, yaw, np.where(np.isfinite(cov), cov, 0.0))

    def _birth(self, detection: DeckPose, t: float, confirmed: bool) -> _TrackEntry:
        track_id = f"{self.config.id_prefix}{self._next_number:03d}"
        self._next_number += 1
        entry = _TrackEntry(
            id=track_id,
            filter=self.filter_factory(self._measurement(detection), self.config.filter),
            born_t=t,
            last_seen_t=t,
            confidence=float(detection.confidence),
            attributes=_carried(detection),
        )
        entry.vote(detection.class_name, float(detection.confidence))
        if confirmed or self.config.confirm_hits <= 1:
            entry.state = "confirmed"
        return entry

    def _correct(self, entry: _TrackEntry, detection: DeckPose, t: float) -> None:
        cfg = self.config
        entry.filter.update(self._measurement(detection))
        entry.vote(detection.class_name, float(detection.confidence))
        entry.hits += 1
        entry.last_seen_t = t
        entry.attributes.update(_carried(detection))
        alpha = cfg.confidence_smoothing
        entry.confidence = alpha * float(detection.confidence) + (1.0 - alpha) * entry.confidence
        if entry.state == "coasting" or (entry.state == "tentative" and entry.hits >= cfg.confirm_hits):
            entry.state = "confirmed"

    def _miss(self, entry: _TrackEntry, t: float) -> bool:
        """Apply a missed step to ``entry``; return False when the track is to be deleted."""
        cfg = self.config
        if entry.state == "tentative":
            steps_left = cfg.confirm_window - entry.steps
            return entry.hits + steps_left >= cfg.confirm_hits
        entry.state = "coasting"
        if entry.filter.stationary:
            return t - entry.last_seen_t <= cfg.max_coast_stationary_s
        return (
            t - entry.last_seen_t <= cfg.max_coast_s
            and position_sigma_m(entry.filter.covariance) <= cfg.max_coast_sigma_m
        )

    def _snapshot(self, entry: _TrackEntry) -> Track:
        cfg = self.config
        t = self._t if self._t is not None else entry.born_t
        mean = entry.filter.mean
        velocity = entry.filter.velocity
        unseen_s = t - entry.last_seen_t
        half_life = cfg.coast_confidence_half_life_s
        fade = 0.5 ** (unseen_s / half_life) if half_life > 0 else 1.0
        return Track(
            id=entry.id,
            class_name=entry.class_name,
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
            attributes=dict(entry.attributes),
        )
