"""The search for an aircraft's outline over its start poses, stage by stage: the search half of
:class:`patriot.pipelines.outline.OutlineRefiner` (the fit from one start is
:mod:`patriot.pipelines.outline_fitting`; how a step's searches share its budget,
:mod:`patriot.pipelines.outline_budget`).

Where the fit from the pose is not trusted, the search tries the other wing state, the tracker's
prediction, small turns, for a new aircraft slides along its cameras' ray, then a heading sweep
(:meth:`OutlineSearch._searching`); a fit far from the prediction must be well supported to
overrule it, and one whose median residual tells a wrong shape is not kept (``outline`` =
"mismatch"). A track whose wide search found nothing where it stands is held to the narrow fits
(:mod:`patriot.pipelines.outline_search_memory`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from patriot.assets import WINGS
from patriot.geometry.outline import OutlineView
from patriot.pipelines.outline_budget import Search, Stage
from patriot.pipelines.outline_fitting import OutlineFitting
from patriot.pipelines.outline_search_memory import SearchOutcome
from patriot.records import DeckPose, wrap_deg


def _moved_to(pose: DeckPose, prior: DeckPose) -> DeckPose:
    """``pose`` (its class, wings, extras) at the prior's position and heading: a fit's start."""
    return replace(pose, x=prior.x, y=prior.y, yaw_deg=prior.yaw_deg)


class OutlineSearch(OutlineFitting):
    """The search over an aircraft's starts (module doc), on the fits of :class:`OutlineFitting`."""

    def _refine_from_starts(
        self,
        pose: DeckPose,
        views: list[OutlineView],
        prior: DeckPose | None,
        *,
        beside_track: bool = False,
        scales: bool = True,
    ) -> DeckPose:
        """:meth:`_searching` run to its end, every stage granted."""
        search = self._searching(pose, lambda: views, prior, beside_track=beside_track, scales=scales)
        try:
            next(search)
            while True:
                search.send(True)
        except StopIteration as stop:
            return stop.value

    def _searching(
        self,
        pose: DeckPose,
        views: Callable[[], list[OutlineView]],
        prior: DeckPose | None,
        *,
        beside_track: bool = False,
        scales: bool = True,
        wide: bool = True,
        outcome: SearchOutcome | None = None,
    ) -> Search:
        """The search for ``pose``'s outline, stage by stage (:class:`Stage`: each yielded before
        it runs, sent True to run it; ``views`` are made when the first one runs). The first
        trusted fit from: the pose (with the other wing state where the solver's
        does not fit), or its prior where that fit is missing or
        disagrees with the prior (then the one of the two with more edge points within 1 px); the
        pose turned by each of ``retry_turns_deg``; with no prior, the pose slid along its
        cameras' ray (:meth:`_along_ray`) and turned by 0 and each retry turn; then the prior (or
        the pose) by each of ``sweep_turns_deg`` (the start with the most edge points within
        1 px: a turned start may settle on the wrong outline, the right one holds more edges).
        ``beside_track`` (a second estimate of a tracked aircraft): no slide and no sweep. A fit that
        disagrees with the prior counts only with ``min_inliers_to_overrule`` edge points within
        1 px; where all fits found fall short of that, the pose without its heading if it is near
        the prior in position. Else the pose itself. Sent False before a stage, the search ends
        there with what its fits so far settle on (:meth:`_stopped`). ``scales``: whether its fits
        run the scale fit (:mod:`patriot.pipelines.outline_scale_memory`). Not ``wide`` (a track
        held by :mod:`patriot.pipelines.outline_search_memory`): no turns, slide or sweep.
        ``outcome``, where given, is told how the search ended."""
        outcome = outcome if outcome is not None else SearchOutcome()
        fits: list[tuple[DeckPose, int] | None] = []
        if not (yield Stage("own", 1)):
            return self._stopped(pose, fits, prior)
        seen = views()
        own = self._refine_one(pose, seen, pose, scales)
        mismatched = own is not None and self._mismatched(own[0])
        known = pose.wings
        if (own is None or mismatched) and known in WINGS:  # the solver's wing state may be wrong
            if not (yield Stage("other_wings", 1)):
                return self._stopped(pose, [None if mismatched else own], prior)
            other = next(w for w in WINGS if w != known)
            second = self._refine_one(pose, seen, replace(pose, wings=other), scales)
            if second is not None and not self._mismatched(second[0]):
                own, mismatched = second, False
            elif second is not None or own is not None:
                own, mismatched = second or own, True
        if mismatched:  # a supported fit from the solver's own pose, of the wrong shape: no retries
            outcome.ended = True
            return self._fallback(pose, own[0])
        fits = [own]
        if prior is not None and (own is None or not self._agrees(own[0], prior)):
            if not (yield Stage("prior", 1)):
                return self._stopped(pose, fits, prior)
            fits.append(self._refine_one(_moved_to(pose, prior), seen, pose, scales))
        retry = self.config.retry_turns_deg
        if not wide:
            return self._ended(pose, fits, prior, outcome)
        if all(fit is None for fit in fits) and retry:
            if not (yield Stage("turns", len(retry))):
                return self._stopped(pose, fits, prior)
            fits += self._turned_fits(pose, retry, seen, pose, scales)
        if beside_track:  # a second estimate of a tracked aircraft, not a new one: no wide search
            return self._ended(pose, fits, prior, outcome)
        shifted = self._along_ray(pose, seen) if prior is None else []
        if all(fit is None for fit in fits) and shifted:  # a new aircraft: slide along the ray
            if not (yield Stage("slide", len(shifted) * (1 + len(retry)))):
                return self._stopped(pose, fits, prior)
            for start in shifted:
                fits += self._turned_fits(start, (0.0, *retry), seen, pose, scales)
        sweep = self.config.sweep_turns_deg
        if all(fit is None for fit in fits) and sweep:  # off by more than the turns reach: sweep
            if not (yield Stage("sweep", len(sweep))):
                return self._stopped(pose, fits, prior)
            base = pose if prior is None else _moved_to(pose, prior)
            fits += self._turned_fits(base, sweep, seen, pose, scales)
        return self._ended(pose, fits, prior, outcome)

    def _ended(
        self,
        pose: DeckPose,
        fits: list[tuple[DeckPose, int] | None],
        prior: DeckPose | None,
        outcome: SearchOutcome,
    ) -> DeckPose:
        """:meth:`_settled` of a search that ran every stage it asked for, told to ``outcome``."""
        outcome.ended = True
        outcome.found_nothing = all(fit is None for fit in fits)
        return self._settled(pose, fits, prior)

    def _stopped(
        self, pose: DeckPose, fits: list[tuple[DeckPose, int] | None], prior: DeckPose | None
    ) -> DeckPose:
        """Where the budget stopped a search: what its fits so far settle on (:meth:`_settled`;
        with none run, the solver's pose), with ``outline`` "unrefined" (no fit ran) or
        "cut" (some did)."""
        settled = self._settled(pose, fits, prior)
        return replace(settled, outline="cut" if fits else "unrefined")

    def _settled(
        self, pose: DeckPose, fits: list[tuple[DeckPose, int] | None], prior: DeckPose | None
    ) -> DeckPose:
        """The pose the fits found from its starts settle on (:meth:`_refine_from_starts`)."""
        found = [fit for fit in fits if fit is not None]
        shaped = [fit for fit in found if not self._mismatched(fit[0])]
        if found and not shaped:
            return self._fallback(pose, found[0][0])
        found = shaped
        standing = [fit for fit in found if self._may_stand(fit, prior)]
        if standing:  # the first of the best-supported: the pose's own fit on a tie
            return max(standing, key=lambda item: item[1])[0]
        if found and self._near(pose, prior):  # fits too weak to overrule the prediction
            return replace(pose, yaw_deg=None, heading_contested=True)
        return pose

    def _along_ray(self, pose: DeckPose, views: list[OutlineView]) -> list[DeckPose]:
        """``pose`` moved by each of ``new_aircraft_shifts_m`` along the mean horizontal direction
        from its views' cameras to it (a box-centre position's error lies mostly along that ray)."""
        at = np.array([pose.x, pose.y])
        direction = np.zeros(2)
        for view in views:
            ray = at - np.asarray(view.camera.center[:2], float)
            direction += ray / max(np.linalg.norm(ray), 1e-9)
        if np.linalg.norm(direction) < 1e-9:  # no views, or views from opposite sides
            return []
        direction /= np.linalg.norm(direction)
        return [
            replace(pose, x=float(at[0] + shift * direction[0]), y=float(at[1] + shift * direction[1]))
            for shift in self.config.new_aircraft_shifts_m
        ]

    def _turned_fits(
        self,
        base: DeckPose,
        turns_deg: tuple[float, ...],
        views: list[OutlineView],
        pose: DeckPose,
        scales: bool = True,
    ) -> list[tuple[DeckPose, int] | None]:
        """:meth:`_refine_one` of ``pose`` from ``base`` turned by each of ``turns_deg``."""
        return [
            self._refine_one(replace(base, yaw_deg=base.yaw_deg + turn), views, pose, scales)
            for turn in turns_deg
        ]

    def _may_stand(self, found: tuple[DeckPose, int], prior: DeckPose | None) -> bool:
        """A fit (pose, edge points within 1 px) that agrees with the prior, or has the support to
        overrule it (``min_inliers_to_overrule``), or has no prior to answer to."""
        fitted, inliers = found
        return prior is None or self._agrees(fitted, prior) or inliers >= self.config.min_inliers_to_overrule

    def _agrees(self, fitted: DeckPose, prior: DeckPose) -> bool:
        """A fitted pose within ``prior_agreement_m`` and ``prior_agreement_deg`` of the prediction."""
        turn = abs(wrap_deg((fitted.yaw_deg or 0.0) - (prior.yaw_deg or 0.0)))
        return self._near(fitted, prior) and turn <= self.config.prior_agreement_deg

    def _near(self, pose: DeckPose, prior: DeckPose | None) -> bool:
        """A pose within ``prior_agreement_m`` of the prediction (in position only)."""
        return (
            prior is not None
            and math.hypot(pose.x - prior.x, pose.y - prior.y) <= self.config.prior_agreement_m
        )
