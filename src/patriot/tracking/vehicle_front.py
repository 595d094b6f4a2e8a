"""Which end of a tracked vehicle is its front: its direction of travel first, a named front
only when sustained and only for a vehicle that has never moved.

A vehicle's pose gives its heading's axis (yaw modulo 180°), and the outline fit
(:mod:`patriot.pipelines.vehicle_outline`) may also name a front: the end whose outline lies
closer to the image's edges. That choice rests on a fraction of a pixel and the light can turn
it round (a low sun lights the seat back and the hitch so that the reversed outline fits
better, for every step of a run). The travel of a moving tractor does not depend on the light:
tractors drive forward most of the time, and back up slowly and briefly. So a track's front
(:class:`VehicleFront`, one a track) comes, in this order of trust, from:

- **travel**: once the track moves at ``min_speed_mps`` or more (and is not parked) and lies
  a measurement ``min_travel_m`` or more from its first, the end of
  the axis nearer its direction of travel. This overrides a front taken from the outline before
  (the track's heading is turned round where the two disagree), once: a front named by travel is
  kept from then on, also while the vehicle backs up (a vehicle does not turn by 180° between
  two steps, so each later axis takes the branch nearer the track's predicted heading). A
  vehicle is non-holonomic: it moves along its body, so where a step's detection has no axis (a
  box seen by one camera tells none, and its outline fit may not be trusted) the direction of
  travel is the axis (:meth:`VehicleFront.travel_axis`, σ ``travel_sigma_deg``), and a moving
  vehicle seen by one camera has a heading too;
- **named**: a vehicle that has never moved takes the front the outline names once the evidence
  for that end leads the evidence for the other by ``named_evidence``: each step that names a
  front adds its ``front_evidence`` (the margin of that end's outline fit over the reversed one's,
  :mod:`patriot.pipelines.vehicle_outline`; a step naming a front without a measure of its
  strength counts ``named_evidence``) for its end, so a few strongly named steps or many weakly
  named ones decide. Until then the track's heading stays unknown: a parked vehicle whose ends
  fit about as well is "not sure" rather than given an end. The evidence goes on adding up:
  should the other end come to lead by ``named_evidence``, the track turns round to it, so a run
  of wrongly named first steps is undone by the steps that follow;
- otherwise none: the measurement is of position only (a vehicle seen parked, its front not
  sustained).

A vehicle whose first motion is backing up is given the wrong end by travel; a parked vehicle
whose outline names the wrong end more strongly than the right one keeps it until it drives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from patriot.errors import PatriotError
from patriot.records import wrap_rad

FrontSource = Literal["none", "named", "travel"]
"""Where a track's front came from (module doc)."""


def nearer_branch(axis_rad: float, reference_rad: float) -> float:
    """The heading (−π, π] among ``axis_rad`` and ``axis_rad + π`` nearer ``reference_rad``."""
    return float(wrap_rad(reference_rad + math.remainder(axis_rad - reference_rad, math.pi)))


def opposed(a_rad: float, b_rad: float) -> bool:
    """True when the headings ``a_rad`` and ``b_rad`` are more than 90° apart."""
    return abs(math.remainder(a_rad - b_rad, 2.0 * math.pi)) > math.pi / 2.0


@dataclass(frozen=True)
class FrontConfig:
    """The front rule's thresholds (module doc), chosen on the validation scenarios
    ``benchmarks/scenarios/vehicles-towing.json``, ``vehicles-dusk.json``,
    ``vehicles-parked-low.json`` and ``vehicles-parked-high.json``
    (``benchmarks/vehicle_heading.py``).

    ``min_speed_mps`` [m/s]: how fast a track must move for its travel to name the front (1.0: a
    parked track's velocity noise stays well under it, a tractor under way is above it within a
    second). ``min_travel_m`` [m]: how far a track's measurement must lie from its first one for its
    travel to name the front (1.0: a parked vehicle seen by one camera has its fitted position
    jump by up to 0.4 m between steps, along its body, which the filter reads as up to 2 m/s). ``named_evidence`` (a fraction of the outline, summed over steps): how far the
    evidence for one end must lead the other's before a track that has never moved takes it, or
    turns round to it (``named_evidence_sweep`` of the benchmark). ``travel_sigma_deg`` [°]: the σ
    of the axis the direction of travel gives a detection without one (3: the track's velocity at
    1 m/s or more from positions known to a decimetre or two, steps 0.2 s apart, points within a
    degree or two of the body's axis on a straight path and lags it by a few degrees in a turn)."""

    min_speed_mps: float = 1.0
    min_travel_m: float = 1.0
    named_evidence: float = 0.05
    travel_sigma_deg: float = 3.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_speed_mps) and self.min_speed_mps > 0.0):
            raise PatriotError(f"front config: min_speed_mps must be > 0, got {self.min_speed_mps}")
        if not (math.isfinite(self.min_travel_m) and self.min_travel_m >= 0.0):
            raise PatriotError(f"front config: min_travel_m must be >= 0, got {self.min_travel_m}")
        if not (math.isfinite(self.named_evidence) and self.named_evidence > 0.0):
            raise PatriotError(f"front config: named_evidence must be > 0, got {self.named_evidence}")
        if not (math.isfinite(self.travel_sigma_deg) and self.travel_sigma_deg > 0.0):
            raise PatriotError(f"front config: travel_sigma_deg must be > 0, got {self.travel_sigma_deg}")


@dataclass(frozen=True)
class FrontDecision:
    """One step's answer: ``heading_rad`` (−π, π] for the measurement (None: position only) and
    ``turn_round``: the track's heading is to be turned by 180° first (travel overrides a named
    front)."""

    heading_rad: float | None
    turn_round: bool = False


@dataclass
class VehicleFront:
    """One vehicle track's front evidence and its source (module doc).

    ``source``: where the track's heading came from; ``candidate_rad``: the end the outline's
    named fronts point to so far (None: none named yet); ``votes``: the evidence of the steps
    that named that end less that of the steps that named the other; ``origin_xy``: the track's first
    measured position [m] (None: not yet)."""

    source: FrontSource = "none"
    candidate_rad: float | None = None
    votes: float = 0.0
    origin_xy: tuple[float, float] | None = None

    def decide(
        self,
        axis_rad: float,
        named: bool,
        evidence: float | None,
        track_yaw_rad: float | None,
        velocity_xy: tuple[float, float],
        parked: bool,
        config: FrontConfig,
        position_xy: tuple[float, float] = (0.0, 0.0),
    ) -> FrontDecision:
        """The heading this step's measurement (axis ``axis_rad``; ``named``: the detection names
        its front, so ``axis_rad`` is that heading, with ``evidence`` for it: None counts
        ``named_evidence``) means for the track whose predicted heading is
        ``track_yaw_rad`` (None: none yet), moving at ``velocity_xy`` [m/s] (``parked``: the filter
        holds it parked), measured at ``position_xy`` [m]. Updates the evidence and the source."""
        weight = (config.named_evidence if evidence is None else max(float(evidence), 0.0)) if named else 0.0
        self._vote(axis_rad, weight)
        if self.source != "travel" and self.moving(velocity_xy, parked, position_xy, config):
            travel = math.atan2(velocity_xy[1], velocity_xy[0])
            heading = nearer_branch(axis_rad, travel)
            turn = track_yaw_rad is not None and opposed(heading, track_yaw_rad)
            self.source = "travel"
            return FrontDecision(heading, turn_round=turn)
        if track_yaw_rad is not None:
            heading = nearer_branch(axis_rad, track_yaw_rad)
            if self.source == "named" and self._leads(config) and opposed(self.candidate_rad, heading):
                # never moved, and the named fronts now lead the other way: follow them
                return FrontDecision(nearer_branch(axis_rad, self.candidate_rad), turn_round=True)
            return FrontDecision(heading)
        if self._leads(config):
            self.source = "named"
            return FrontDecision(nearer_branch(axis_rad, self.candidate_rad))
        return FrontDecision(None)

    def moving(
        self,
        velocity_xy: tuple[float, float],
        parked: bool,
        position_xy: tuple[float, float],
        config: FrontConfig,
    ) -> bool:
        """True when the track moves (velocity ``velocity_xy`` [m/s] at ``min_speed_mps`` or more,
        not ``parked``) and its measurement ``position_xy`` [m] lies ``min_travel_m`` or more from
        its first one (the first call's ``position_xy`` is that one)."""
        if self.origin_xy is None:
            self.origin_xy = (float(position_xy[0]), float(position_xy[1]))
        speed = math.hypot(*velocity_xy)
        travelled = math.dist(position_xy, self.origin_xy)
        return not parked and speed >= config.min_speed_mps and travelled >= config.min_travel_m

    def travel_axis(
        self,
        velocity_xy: tuple[float, float],
        parked: bool,
        position_xy: tuple[float, float],
        config: FrontConfig,
    ) -> float | None:
        """The direction of travel (rad, (−π, π]) as a measurement's axis where the track is
        :meth:`moving`, else None (a parked or slow vehicle's velocity tells no direction)."""
        if not self.moving(velocity_xy, parked, position_xy, config):
            return None
        return math.atan2(velocity_xy[1], velocity_xy[0])

    def _leads(self, config: FrontConfig) -> bool:
        """True when the named fronts' evidence points to one end by ``named_evidence`` or more
        (less a rounding margin: evidence summed over steps)."""
        return self.candidate_rad is not None and self.votes >= config.named_evidence - 1e-9

    def _vote(self, axis_rad: float, weight: float) -> None:
        """Add this step's evidence ``weight`` (0: no front named) for or against the end held so
        far; the end follows the axis as the vehicle turns."""
        if self.candidate_rad is not None:
            self.candidate_rad = nearer_branch(axis_rad, self.candidate_rad)
        if weight <= 0.0:
            return
        if self.candidate_rad is None:
            self.candidate_rad, self.votes = float(wrap_rad(axis_rad)), weight
        elif opposed(axis_rad, self.candidate_rad):
            self.votes -= weight
            if self.votes < 0.0:  # the other end now leads
                self.candidate_rad, self.votes = float(wrap_rad(axis_rad)), -self.votes
        else:
            self.votes += weight
