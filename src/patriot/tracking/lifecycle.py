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
    ``confirm_evidence``: None (hits alone confirm), or a rule by birth evidence: each measured step
    of a tentative track carries its detection's ``birth_evidence`` (the log-likelihood ratio,
    person against clutter, of :mod:`patriot.pipelines.person_evidence`, nats; a detection without
    one carries ``logit`` of its confidence), an unmeasured one 0; a hit is then a step whose
    evidence favours a person (> 0), ``confirm_hits`` of them within the last ``confirm_window``
    steps confirm, and so, sooner, do ``evidence_hits`` hits once the evidence of the last
    ``confirm_window`` steps sums to ``confirm_evidence``: a person seen well by two cameras is
    confirmed at his second step, one seen by one camera at a modest score by as many hits as
    before, and a fixed artefact whose score is below even odds, or that another camera viewing
    the point does not see, never.
    """

    birth_confidence: float
    confirm_hits: int
    confirm_window: int
    confirm_at_start: bool = True
    max_coast_s: float = 10.0
    confirm_evidence: float | None = None
    evidence_hits: int = 2

    def __post_init__(self) -> None:
        if not (0.0 <= self.birth_confidence <= 1.0 and 1 <= self.confirm_hits <= self.confirm_window):
            raise PatriotError(
                "tracker lifecycle: need 0 <= birth_confidence <= 1, 1 <= confirm_hits <= confirm_window"
            )
        if not (math.isfinite(self.max_coast_s) and self.max_coast_s >= 0):
            raise PatriotError("tracker lifecycle: max_coast_s must be a number >= 0")
        if self.confirm_evidence is not None and not math.isfinite(self.confirm_evidence):
            raise PatriotError("tracker lifecycle: confirm_evidence must be a finite number of nats")
        if not 1 <= self.evidence_hits <= self.confirm_window:
            raise PatriotError("tracker lifecycle: need 1 <= evidence_hits <= confirm_window")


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
#: person track is born from a fused confidence of 0.5 and confirmed by its birth evidence (the
#: log-likelihood ratio, person against clutter, of each step's cameras,
#: :mod:`patriot.pipelines.person_evidence`): by 4 hits that favour a person within its first 5
#: steps, or by 2 hits once its last 5 steps sum to 1.5 nats (a crew member whom two cameras score
#: 0.7 or more: at his second step); deleted after 5 s unseen. Why the evidence and not hits of the
#: fused confidence: the fused confidence, ``1 - prod(1 - s)``, takes two cameras' boxes as
#: independent chances that a person is there, so two boxes at 0.41 on one stretch of marking in
#: haze fuse to 0.65 and make a ghost on 17 of 20 steps whatever the hits ask; summed per camera
#: their log-odds are -0.7 nats, while a person two cameras score 0.9 brings +4.4. The deck-edge
#: lights at the stern (one camera, 0.45 every frame) are below even odds, and a second camera
#: views that deck point with a person's pixels and finds nothing. Against 4 hits of 5 at a fused
#: confidence of 0.5, on the validation renders (``benchmarks/people_ghosts.py``,
#: ``benchmarks/people_step_blame.py``): suite ghosts 0 against 0.085 a step, crew person-steps
#: within 1 m 198 against 184 of 260, no ID switch; on the far denser synthetic false boxes of the
#: validation ghost streams (``benchmarks/person_evidence_streams.py``) 0.057 against 0.093 ghosts
#: a step, and 0.38 with the box scores alone (no camera's miss counted): there the misses carry
#: it, as one-frame boxes fall where several cameras look. The numbers are those of the grid (birth confidence 0.4 or 0.5 x 3-4 hits x 1-3 nats)
#: with the most crew person-steps within 1 m that holds ghosts to 0.05 a step on both render sets
#: and to no more than those 4 hits alone on the streams. A person whom one camera alone sees at a
#: score below 0.5 stays unreported: nothing in his boxes tells him from the lights.
DETECTED_PERSON_LIFECYCLE = Lifecycle(
    birth_confidence=0.5,
    confirm_hits=4,
    confirm_window=5,
    confirm_at_start=False,
    max_coast_s=5.0,
    confirm_evidence=1.5,
    evidence_hits=2,
)
