"""Which tracked aircraft may skip the outline's scale fit this time step.

The scale fit (:meth:`patriot.pipelines.outline.OutlineRefiner._with_scales`) refits a trusted
outline fit with the model's length and span scales free, and keeps that fit only where the
airframe is a few percent off its model. An airframe's scales do not change from one time step to
the next, yet the refit costs most of the outline stage where an aircraft is tracked (the first fit
starts at the prediction, the scale fit then runs all of its passes): on the built-in clip at
960×540 it was about half of the outline's CPU time in a tracked time step (``benchmarks/
live_profile.py`` times it as its own stage).

So the memory here keeps, per track (its id, the type and the wing state its pose is fitted as:
another model is another question), how many of its scale fits in a row left it at the model's
scales. Once ``confirmations`` in a row did, the track's fits skip the scale fit for ``skip_steps``
time steps and then run it once more: a check at the model's scales renews the skip, a kept scale
fit ends it (the count starts again). An airframe found off its model is never skipped, so its
poses are those of a scale fit every step. A new aircraft (no track yet) always runs it.

Updated after a step's searches have all settled (never during them), so the searches' order and
worker count do not change what it says; entries of tracks that are no longer predicted are
dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from patriot.records import DeckPose

TrackKey = tuple[str, str, str]  # (track id, class name, wing state)
ScaleKey = TrackKey


def track_key(pose: DeckPose, prior: DeckPose | None) -> TrackKey | None:
    """The record a pose's fits belong to in a per-track memory: its prediction's track, its type
    and wing state; None for a pose without a tracked prediction."""
    if prior is None or prior.id is None:
        return None
    return (str(prior.id), pose.class_name, str(pose.wings))


def of_live_tracks(records: dict[TrackKey, Any], priors: list[DeckPose]) -> dict[TrackKey, Any]:
    """``records`` less those of tracks that are not among this step's predictions ``priors``."""
    alive = {str(p.id) for p in priors if p.id is not None}
    return {key: value for key, value in records.items() if key[0] in alive}


@dataclass
class ScaleChecks:
    """One track's record: scale fits in a row that kept the model's scales, and the time steps
    left in which its fits skip the scale fit."""

    nominal_in_row: int = 0
    skip_left: int = 0


@dataclass
class ScaleMemory:
    """Per-track memory of scale fits (module doc). ``confirmations`` ≤ 0 or ``skip_steps`` ≤ 0:
    off (every fit runs its scale fit)."""

    confirmations: int
    skip_steps: int
    checks: dict[ScaleKey, ScaleChecks] = field(default_factory=dict)

    @property
    def enabled(self) -> bool:
        return self.confirmations > 0 and self.skip_steps > 0

    key = staticmethod(track_key)

    def begin_step(self, priors: list[DeckPose]) -> None:
        """Forget the tracks that are not among this step's predictions."""
        self.checks = of_live_tracks(self.checks, priors)

    def fits_scales(self, key: ScaleKey | None) -> bool:
        """Whether this step's fits of the track run the scale fit."""
        if not self.enabled or key is None:
            return True
        checks = self.checks.get(key)
        return checks is None or checks.skip_left <= 0

    def record(self, key: ScaleKey | None, fitted_scales: bool, settled: DeckPose) -> None:
        """What this step's search settled on: ``settled`` (the refiner's pose before its
        combination with the keypoint pose), after fits that ran the scale fit or not."""
        if not self.enabled or key is None:
            return
        checks = self.checks.setdefault(key, ScaleChecks())
        if not fitted_scales:
            checks.skip_left -= 1
            return
        if settled.outline_px is None:  # no trusted fit: nothing learnt about the airframe
            return
        if settled.outline_scales is None:
            checks.nominal_in_row += 1
            if checks.nominal_in_row >= self.confirmations:
                checks.skip_left = self.skip_steps
        else:
            checks.nominal_in_row = 0
            checks.skip_left = 0
