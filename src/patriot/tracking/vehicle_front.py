"""Which end of a tracked vehicle is its front: its direction of travel first, a named front
only when sustained and only for a vehicle that has never moved.

A vehicle's pose gives its heading's axis (yaw modulo 180°), and the outline fit
(:mod:`patriot.pipelines.vehicle_outline`) may also name a front: the end whose outline lies
closer to the image's edges. That choice rests on a fraction of a pixel and the light can turn
it round (a low sun lights the seat back and the hitch so that the reversed outline fits
better, for every step of a run). The travel of a moving tractor does not depend on the light:
tractors drive forward most of the time, and back up slowly and briefly. So a track's front
(:class:`VehicleFront`, one a track) comes, in this order of trust, from:

- **travel**: once the track moves at ``min_speed_mps`` or more (and is not parked), the end of
  the axis nearer its direction of travel. This overrides a front taken from the outline before
  (the track's heading is turned round where the two disagree), once: a front named by travel is
  kept from then on, also while the vehicle backs up (a vehicle does not turn by 180° between
  two steps, so each later axis takes the branch nearer the track's predicted heading);
- **named**: a vehicle that has never moved takes the front the outline names once it has named
  that end on ``named_steps`` more steps than the other (net votes over the track's life, each
  step's named heading compared with the end leading so far); until then the track's heading
  stays unknown. The votes go on counting: should the other end come to lead by ``named_steps``,
  the track turns round to it, so a run of wrongly named first steps is undone by the steps that
  follow, and one wrongly named step among many right ones changes nothing;
- otherwise none: the measurement is of position only (a vehicle seen parked, its front not
  sustained).

A vehicle whose first motion is backing up is given the wrong end by travel; a parked vehicle
whose outline names the wrong end for ``named_steps`` steps keeps it until it drives.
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
    ``benchmarks/scenarios/vehicles-towing.json`` and ``vehicles-dusk.json``
    (``benchmarks/vehicle_heading.py``).

    ``min_speed_mps`` [m/s]: how fast a track must move for its travel to name the front (1.0: a
    parked track's velocity noise stays well under it, a tractor under way is above it within a
    second). ``named_steps``: how many more steps the outline must name one end than the other
    before a track that has never moved takes it, or turns round to it (1: the first named front
    is taken, and the lead of the votes is followed). 1 scores best on both validation scenarios
    (``named_steps_sweep``), which name the wrong end on at most 1 % of their steps: each step of
    waiting costs a parked vehicle's track a step without a heading, and no wrongly named run
    there is undone by waiting longer."""

    min_speed_mps: float = 1.0
    named_steps: int = 1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_speed_mps) and self.min_speed_mps > 0.0):
            raise PatriotError(f"front config: min_speed_mps must be > 0, got {self.min_speed_mps}")
        if self.named_steps < 1:
            raise PatriotError(f"front config: named_steps must be >= 1, got {self.named_steps}")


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
    named fronts point to so far (None: none named yet); ``votes``: the steps that named that end
    less the steps that named the other."""

    source: FrontSource = "none"
    candidate_rad: float | None = None
    votes: int = 0

    def decide(
        self,
        axis_rad: float,
        named: bool,
        track_yaw_rad: float | None,
        velocity_xy: tuple[float, float],
        parked: bool,
        config: FrontConfig,
    ) -> FrontDecision:
        """The heading this step's measurement (axis ``axis_rad``; ``named``: the detection names
        its front, so ``axis_rad`` is that heading) means for the track whose predicted heading is
        ``track_yaw_rad`` (None: none yet), moving at ``velocity_xy`` [m/s] (``parked``: the filter
        holds it parked). Updates the evidence and the source."""
        self._vote(axis_rad, named)
        speed = math.hypot(*velocity_xy)
        if self.source != "travel" and not parked and speed >= config.min_speed_mps:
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

    def _leads(self, config: FrontConfig) -> bool:
        """True when the named fronts point to one end by ``named_steps`` or more."""
        return self.candidate_rad is not None and self.votes >= config.named_steps

    def _vote(self, axis_rad: float, named: bool) -> None:
        """Count this step's named front (if any) for or against the end held so far; the end
        follows the axis as the vehicle turns."""
        if self.candidate_rad is not None:
            self.candidate_rad = nearer_branch(axis_rad, self.candidate_rad)
        if not named:
            return
        if self.candidate_rad is None:
            self.candidate_rad, self.votes = float(wrap_rad(axis_rad)), 1
        elif opposed(axis_rad, self.candidate_rad):
            self.votes -= 1
            if self.votes < 0:  # the other end now leads
                self.candidate_rad, self.votes = float(wrap_rad(axis_rad)), 1
        else:
            self.votes += 1
