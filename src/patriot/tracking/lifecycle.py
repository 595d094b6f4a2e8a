"""Birth and death rules of a class's tracks, where a class needs its own (deck crew)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from patriot.errors import PatriotError


@dataclass(frozen=True)
class Lifecycle:
    """Birth and death rules of one class's tracks (:attr:`TrackerConfig.lifecycles`).

    ``birth_confidence``: a detection left unmatched starts a tentative track only from this fused
    confidence, and only detections this confident are hits of a tentative track; ``confirm_hits``
    of them within its first ``confirm_window`` steps confirm it;
    ``confirm_at_start``: whether tracks born at the very first step are confirmed at once;
    ``max_coast_s``: a confirmed track unseen this long is deleted, parked or not;
    ``confirm_evidence``: None, or the evidence (nats) a tentative track must also have summed
    over its last ``confirm_window`` steps: each measured step adds its detection's
    ``birth_evidence`` (the log-likelihood ratio person against clutter of
    :mod:`patriot.pipelines.person_evidence`; a detection without one adds ``logit`` of its
    confidence), an unmeasured one nothing; with it, ``confirm_hits`` is the fewest hits that
    confirm, so a person seen well by several cameras is confirmed after that many steps and a
    fixed artefact that one camera sees and another, viewing the point, does not never is.
    """

    birth_confidence: float
    confirm_hits: int
    confirm_window: int
    confirm_at_start: bool = True
    max_coast_s: float = 10.0
    confirm_evidence: float | None = None

    def __post_init__(self) -> None:
        if not (0.0 <= self.birth_confidence <= 1.0 and 1 <= self.confirm_hits <= self.confirm_window):
            raise PatriotError(
                "tracker lifecycle: need 0 <= birth_confidence <= 1, 1 <= confirm_hits <= confirm_window"
            )
        if not (math.isfinite(self.max_coast_s) and self.max_coast_s >= 0):
            raise PatriotError("tracker lifecycle: max_coast_s must be a number >= 0")
        if self.confirm_evidence is not None and not math.isfinite(self.confirm_evidence):
            raise PatriotError("tracker lifecycle: confirm_evidence must be a finite number of nats")


#: Deck crew: a person track is born from a fused confidence of 0.6, confirmed by 4 hits of that
#: confidence within its first 5 steps (0.6–0.8 s at 5 Hz), never confirmed at the first step
#: without them, and deleted after 5 s unseen. What it rejects: a box on a shadow or a deck marking
#: that one camera's detector gives now and then (a one-frame box, a box flickering on and off, a
#: marking found every few frames at low confidence); what it keeps: a crew member seen by two or
#: more cameras, confirmed within a second, who stays one track through a few seconds behind an
#: aircraft. The numbers are the rule of a grid (birth confidence × hits) that holds ghosts to 0.05
#: a step with every real person confirmed within 1 s on the validation streams of
#: :mod:`patriot.evaluation.ghost_crew` (its ``VALIDATION_SEEDS``; the grid and its scores:
#: ``benchmarks/person_lifecycle.py``).
PERSON_LIFECYCLE = Lifecycle(
    birth_confidence=0.6, confirm_hits=4, confirm_window=5, confirm_at_start=False, max_coast_s=5.0
)

#: Deck crew placed from the people detector's boxes (:mod:`patriot.pipelines.people_stage`): a
#: person track is born from a fused confidence of 0.5, confirmed by 4 hits of that confidence
#: within its first 5 steps (0.6–0.8 s at 5 Hz), and deleted after 5 s unseen. The detector scores
#: a crew member whom two cameras see, or one camera well, 0.5–0.9, where :data:`PERSON_LIFECYCLE`'s
#: 0.6 leaves many unborn; below 0.5 its scores for crew seen by one camera far off (0.4–0.5) and
#: for the deck-edge lights at the stern in the aft camera (0.45) overlap, so those crew stay
#: unreported (nor do the lights' boxes fail the person height check of the ground stage,
#: :mod:`patriot.geometry.person_height`: 160 m off, a person is as small). The numbers are the rule of a grid (birth confidence 0.4–0.6 × 2–5 hits) with the
#: most person-steps within 1 m among those that make no more ghosts than :data:`PERSON_LIFECYCLE`
#: on the validation suite's renders (``benchmarks/people_ghosts.py``), hold them to 0.05 a step and
#: add no ID switch on two tracked validation crew renders (``benchmarks/people_step_blame.py``),
#: the ground stage's person boxes through its height check.
DETECTED_PERSON_LIFECYCLE = Lifecycle(
    birth_confidence=0.5, confirm_hits=4, confirm_window=5, confirm_at_start=False, max_coast_s=5.0
)
