"""Which tracked aircraft may skip the outline's wide search this time step.

Where no fit from a tracked aircraft's pose or its prediction is trusted, its search goes on to
the wide starts (:meth:`patriot.pipelines.outline_search.OutlineSearch._searching`): the small
turns of the pose, then the heading sweep about the prediction, about twenty fits. An aircraft
whose outline no start fits (low-contrast paint under blur and compression, a model that is not
its shape) fails that search at every time step while it stands where it stood: the same starts
meet the same edges, and each step pays the twenty fits again for nothing.

So the memory here keeps, per track (its id, the type and the wing state its pose is fitted as:
another model is another search), where its last wide search found no trusted fit: the
prediction and the keypoint pose of that step. While both stay within ``within_m`` and
``within_deg`` of those (each start of a new wide search would lie within the reach of one that
failed), for at most ``hold_steps`` time steps, the track's search is held to its narrow stages:
the fits from the pose (both wing states) and from the prediction, which still find the aircraft
the moment its outline fits from where it is. A held search that finds a trusted fit ends the
hold; one whose pose or prediction has moved beyond the bounds, or whose hold has run out,
searches wide again, and a failure there starts a new hold from its own step. A new aircraft (no
track yet) and a second estimate of a tracked one (no wide search of its own) are never held.

A held search runs none of the starts that failed, so its pose is the one the wide search would
have settled on whenever that search would have failed again: the solver's pose (the wide stages
run only where every fit so far found nothing).

Updated after a step's searches have all settled (never during them), so the searches' order and
worker count do not change what it says; entries of tracks that are no longer predicted are
dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from patriot.pipelines.outline_scale_memory import TrackKey, of_live_tracks, track_key
from patriot.records import DeckPose, wrap_deg

SearchKey = TrackKey


@dataclass
class SearchOutcome:
    """How one aircraft's search ended, filled in by the search itself: ``ended`` (it ran every
    stage it asked for; False where the step's budget stopped it) and ``found_nothing`` (no start
    gave a trusted fit, of any shape)."""

    ended: bool = False
    found_nothing: bool = False


@dataclass(frozen=True)
class FailedSearch:
    """Where a track's wide search found no trusted fit: the prediction's and the keypoint pose's
    (x m, y m, yaw deg) at that step, and the time steps left in which its search is held."""

    prior: tuple[float, float, float]
    pose: tuple[float, float, float]
    held_left: int


def _place(pose: DeckPose) -> tuple[float, float, float]:
    return (pose.x, pose.y, float(pose.yaw_deg or 0.0))


def _within(
    a: tuple[float, float, float], b: tuple[float, float, float], metres: float, degrees: float
) -> bool:
    return math.hypot(a[0] - b[0], a[1] - b[1]) <= metres and abs(wrap_deg(a[2] - b[2])) <= degrees


@dataclass
class SearchMemory:
    """Per-track memory of failed wide searches (module doc). ``hold_steps`` ≤ 0: off (every
    search may go wide)."""

    hold_steps: int
    within_m: float
    within_deg: float
    failed: dict[SearchKey, FailedSearch] = field(default_factory=dict)

    @property
    def enabled(self) -> bool:
        return self.hold_steps > 0

    key = staticmethod(track_key)

    def begin_step(self, priors: list[DeckPose]) -> None:
        """Forget the tracks that are not among this step's predictions."""
        self.failed = of_live_tracks(self.failed, priors)

    def searches_wide(self, key: SearchKey | None, pose: DeckPose, prior: DeckPose | None) -> bool:
        """Whether this step's search of ``pose`` (with its prediction ``prior``) may run the wide
        stages: False only while a hold of its track lasts and both the prediction and the pose
        stay within the bounds of where the failed search stood."""
        if not self.enabled or key is None or prior is None:
            return True
        failed = self.failed.get(key)
        if failed is None or failed.held_left <= 0:
            return True
        stayed = _within(_place(prior), failed.prior, self.within_m, self.within_deg) and _within(
            _place(pose), failed.pose, self.within_m, self.within_deg
        )
        return not stayed

    def record(
        self,
        key: SearchKey | None,
        wide: bool,
        outcome: SearchOutcome,
        pose: DeckPose,
        prior: DeckPose | None,
    ) -> None:
        """What this step's search of ``pose`` (its keypoint pose, with the prediction ``prior``)
        came to: run ``wide`` or held, and its ``outcome``. A search the budget stopped teaches
        nothing; a trusted fit ends the hold; a wide search that found nothing starts one."""
        if not self.enabled or key is None or prior is None or not outcome.ended:
            return
        if not outcome.found_nothing:
            self.failed.pop(key, None)
        elif wide:
            self.failed[key] = FailedSearch(_place(prior), _place(pose), self.hold_steps)
        elif key in self.failed:
            failed = self.failed[key]
            self.failed[key] = FailedSearch(failed.prior, failed.pose, failed.held_left - 1)
