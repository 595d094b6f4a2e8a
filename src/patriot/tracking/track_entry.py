"""The deck tracker's own record of one track (:class:`TrackEntry`): its filter, type belief and
lifecycle counters, the evidence of the step in progress, and the :class:`patriot.records.Track`
snapshot it reports."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from patriot.assets import Wings, wing_state
from patriot.records import DeckPose, Track, TrackState, TypeEvidence, wrap_deg
from patriot.tracking.filters import PoseFilter
from patriot.tracking.footprint import Footprint, aircraft_footprint
from patriot.tracking.type_belief import TypeBelief
from patriot.tracking.vehicle_front import VehicleFront


@dataclass
class TrackEntry:
    """The tracker's own bookkeeping for one track (the public snapshot is :class:`Track`).

    ``serial``: the order of birth (the older of two tracks has the smaller); ``born_t`` and
    ``last_seen_t`` [s]: its birth and its last measurement; ``confidence``: the smoothed
    confidence of its detections; ``hits``: measurements taken, ``steps``: time steps lived;
    ``evidence`` and ``wings_seen``: the type evidence and wing states of this step's detections,
    for the belief (a newborn's belief has taken its first detection's at once: ``observed``);
    ``side_number``: the side number an operator gave the track (None: none given), reported with
    it; ``front``: a vehicle track's front evidence (:mod:`patriot.tracking.vehicle_front`);
    ``birth_nats``: a tentative track's birth evidence of each step lived, nats (0: unmeasured;
    :class:`patriot.tracking.lifecycle.Lifecycle`'s ``confirm_evidence``); ``last_seen_xy``: where its
    measurement at ``last_seen_t`` put it, (x, y) [m] (None: not recorded)."""

    id: str
    serial: int
    filter: PoseFilter
    born_t: float
    last_seen_t: float
    confidence: float
    belief: TypeBelief
    state: TrackState = "tentative"
    hits: int = 1
    steps: int = 1
    evidence: list[TypeEvidence] = field(default_factory=list)
    wings_seen: list[Wings] = field(default_factory=list)
    observed: tuple[list[TypeEvidence], list[Wings]] = field(default_factory=lambda: ([], []))
    side_number: str | None = None
    front: VehicleFront = field(default_factory=VehicleFront)
    birth_nats: list[float] = field(default_factory=list)
    last_seen_xy: tuple[float, float] | None = None

    @property
    def class_name(self) -> str:
        """The track's class: its belief's most probable one."""
        return self.belief.best()[0]

    def take(self, detection: DeckPose) -> None:
        """Keep a detection's type evidence and wing state for this step's belief update."""
        self.evidence.append(type_evidence(detection))
        wings = wing_state(detection.wings)
        if wings is not None:
            self.wings_seen.append(wings)

    def seen(self, t: float, xy: tuple[float, float] | None = None) -> None:
        """Record a measurement at ``t`` [s]: its time and where it put the asset, ``xy`` [m] (a
        detection's position, taken even where the filter held it as an outlier: the asset was
        there), else the filter's (x, y) after it."""
        self.last_seen_t = t
        if xy is None:
            mean = self.filter.mean
            xy = (float(mean[0]), float(mean[1]))
        self.last_seen_xy = (float(xy[0]), float(xy[1]))

    def observe(self) -> None:
        """Update the belief with this step's evidence, if any (a measured step)."""
        if self.evidence or self.wings_seen:
            self.belief.observe(self.evidence, self.wings_seen)
        self.observed = (self.evidence, self.wings_seen)
        self.evidence, self.wings_seen = [], []

    def footprint(self) -> Footprint | None:
        """The track's aircraft footprint at its filtered pose (None: no aircraft, no heading)."""
        if not self.filter.has_yaw:
            return None
        wings = self.belief.best_wings()
        mean = self.filter.mean
        return aircraft_footprint(
            self.class_name, None if wings is None else wings[0], mean[0], mean[1], math.degrees(mean[2])
        )

    def absorb(self, other: TrackEntry) -> None:
        """Take in ``other``, a younger track of the same aircraft: its belief is absorbed; the
        filter of the one measured last (this one's on a tie) goes on under this id."""
        self.belief.absorb(other.belief)
        if other.last_seen_t > self.last_seen_t:
            self.filter, self.last_seen_t, self.state = other.filter, other.last_seen_t, other.state
            self.last_seen_xy = other.last_seen_xy
        self.hits = max(self.hits, other.hits)
        self.confidence = max(self.confidence, other.confidence)

    def snapshot(self, t: float, coast_confidence_half_life_s: float) -> Track:
        """The track at time ``t`` [s] (its filter already there), its confidence halved every
        ``coast_confidence_half_life_s`` unseen (0: never faded)."""
        mean = self.filter.mean
        velocity = self.filter.velocity
        unseen_s = t - self.last_seen_t
        half_life = coast_confidence_half_life_s
        fade = 0.5 ** (unseen_s / half_life) if half_life > 0 else 1.0
        class_name, type_probability = self.belief.best()
        wings = self.belief.best_wings()
        return Track(
            id=self.id,
            class_name=class_name,
            state=self.state,
            t=t,
            x=float(mean[0]),
            y=float(mean[1]),
            yaw_deg=wrap_deg(math.degrees(mean[2])) if self.filter.has_yaw else None,
            velocity=np.array([velocity[0], velocity[1], math.degrees(velocity[2])]),
            covariance=self.filter.covariance,
            confidence=float(self.confidence * fade),
            born_t=self.born_t,
            last_seen_t=self.last_seen_t,
            hits=self.hits,
            stationary=self.filter.stationary,
            side_number=self.side_number,
            wings=None if wings is None else wings[0],
            type_confidence=type_probability if len(self.belief.types) > 1 else None,
            wings_confidence=None if wings is None else wings[1],
        )


def type_evidence(detection: DeckPose) -> TypeEvidence:
    """A detection's type evidence: the pipeline's, else its class at its confidence."""
    if detection.type_evidence is not None:
        return detection.type_evidence
    return TypeEvidence(votes=((detection.class_name, float(detection.confidence)),))
