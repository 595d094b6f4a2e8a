"""A track's belief over its aircraft type and its wing state: evidence weighed over time.

Each belief is a categorical distribution held as log-weights ``w`` (probabilities
``softmax(w)``): over the aircraft types of ``assets/aircraft`` for an aircraft (over the classes
seen, for any other asset), and over the wing states ``spread`` / ``folded`` once one is measured.
Each time step in which the track is measured, :meth:`TypeBelief.observe` applies, in turn:

1. **forgetting**: ``w ← forgetting · w``, the belief tempered towards uniform. Under evidence of at
   most E nats a step the log-odds stay below ``E / (1 − forgetting)``, and a sustained reversal of
   the evidence turns the belief over within ``ln 2 / −ln(forgetting)`` measured steps whatever
   came before (23 at 0.97). Only measured steps forget: a parked aircraft hidden for a minute
   keeps its type.
2. **the detector**: each camera's detection names a class with a confidence ``c`` (a keypoint
   pipeline's: the set's mean keypoint confidence); the named class gains
   ``c · detector_log_odds / n`` for ``n`` detections of the step. The cameras see one aircraft in
   one light through one network, so their errors go together: their votes are averaged, not
   summed, and the step's detector evidence is at most ``detector_log_odds``.
3. **the fits** (:class:`patriot.records.TypeFit`, where the solver fitted several types to the
   same keypoints): each type's robust Gaussian log-likelihood of its reprojection residuals
   ``r_i`` (px), ``−½ Σ min(r_i² / σ², outlier_sigmas²)``, with ``σ`` the best fit's RMS (floored at
   ``min_sigma_px``: the noise the keypoints show this step, so a blurred, noisy view
   discriminates less), times ``fit_weight``, relative to the best type and capped at
   ``−max_fit_log_odds``. The fit evidence redistributes probability among the types fitted only
   (a type not fitted keeps its share: nothing was measured about it).
4. **the outlines** (:class:`patriot.records.OutlineTypeFit`, where the outline stage fitted
   several types' meshes to the images: :mod:`patriot.pipelines.outline_types`): each type's
   log-likelihood as the outline stage scored it (nats relative to the best, bounded there by
   ``OutlineTypesConfig.max_log_odds``), redistributing probability among the types fitted only,
   averaged over the step's poses that carry outline fits, as the keypoint fits are.
5. **the wings**: the measured wing state gains ``wing_log_odds``.

The reported type is the argmax with its probability (``type_confidence``), the wing state
likewise. Where the top probability is under ``unsure_below``, :meth:`TypeBelief.candidates` names
the types still in play, for the solver to fit them all (:mod:`patriot.pipelines.solving`).

>>> belief = TypeBelief.start("fa18")
>>> belief.observe([TypeEvidence(votes=(("fa18", 0.9),))])
>>> belief.best()[0], belief.best()[1] > 1 / 3
('fa18', True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
from scipy.special import logsumexp, softmax

from patriot.assets import WINGS, Wings, aircraft_classes
from patriot.records import OutlineTypeFit, TypeEvidence, TypeFit


@dataclass(frozen=True)
class TypeBeliefConfig:
    """The weights of :class:`TypeBelief` (module doc); log-odds in nats.

    ``forgetting`` (per measured step, in (0, 1]): how much of the belief's log-odds a measured step
    keeps before its evidence is added; 0.97 turns a belief over after about 23 steps of
    contrary evidence (2.3 s at 10 Hz), while any one step's evidence is bounded, so a belief
    never becomes certain beyond recall.
    ``detector_log_odds``: what a fully confident detection adds to the class it names over each
    other one; ln 2 takes the named type to be twice as likely as each other of three, a detector
    right half of the time: what a network can be worth in light and noise it was not trained for.
    ``fit_weight`` (in (0, 1]): the share of the keypoints' log-likelihood counted. A crop's
    keypoints are read by one network from one image, and a wrong type misfits neighbouring
    keypoints together (a wing's tip, fold and leading edge): about a quarter of them count as
    independent.
    ``outlier_sigmas``: a residual beyond this many σ counts as an outlier, a fixed cost
    (``½ outlier_sigmas²`` nats): one wrong keypoint does not decide the type.
    ``min_sigma_px``: the floor of the residual scale σ; heatmap keypoints are not better than
    about a pixel.
    ``max_fit_log_odds``: the most a step's fits say against a type (3 nats, 20:1): one step's
    keypoints can mislead (a part hidden, a crop on two aircraft), several steps together decide.
    ``wing_log_odds``: what a measured wing state adds to it (ln 4: the solver's wing call, by the
    keypoints that fit, right about four times in five).
    ``unsure_below``: a top type probability under this asks the solver to fit the rivals too.
    ``candidate_min_probability``: a type under this probability is not fitted as a rival (it has
    lost by 20:1 or more).
    """

    forgetting: float = 0.97
    detector_log_odds: float = math.log(2.0)
    fit_weight: float = 0.25
    outlier_sigmas: float = 3.0
    min_sigma_px: float = 1.0
    max_fit_log_odds: float = 3.0
    wing_log_odds: float = math.log(4.0)
    unsure_below: float = 0.9
    candidate_min_probability: float = 0.05

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"TypeBeliefConfig.{item.name} must be a finite number >= 0, got {value!r}")
        for name in ("forgetting", "fit_weight"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ValueError(f"TypeBeliefConfig.{name} must be in (0, 1]")
        for name in ("unsure_below", "candidate_min_probability"):
            if not getattr(self, name) <= 1.0:
                raise ValueError(f"TypeBeliefConfig.{name} must be in [0, 1]")
        if self.min_sigma_px <= 0.0:
            raise ValueError("TypeBeliefConfig.min_sigma_px must be > 0")


def fit_log_likelihoods(fits: list[TypeFit], config: TypeBeliefConfig) -> dict[str, float]:
    """Each fitted type's weighted log-likelihood (nats) relative to the best, in
    ``[−max_fit_log_odds, 0]`` (module doc, step 3); a type fitted twice keeps its better fit.
    A type that used fewer keypoints than another counts the missing ones as outliers."""
    if not fits:
        return {}
    rms = [fit.rms_px for fit in fits if math.isfinite(fit.rms_px)]
    sigma = max(config.min_sigma_px, min(rms, default=config.min_sigma_px))
    most = max(len(fit.residuals_px) for fit in fits)
    cap = config.outlier_sigmas**2
    raw: dict[str, float] = {}
    for fit in fits:
        squared = np.minimum((np.asarray(fit.residuals_px, float) / sigma) ** 2, cap)
        value = -0.5 * (float(squared.sum()) + (most - len(squared)) * cap)
        raw[fit.class_name] = max(raw.get(fit.class_name, -math.inf), value)
    best = max(raw.values())
    return {
        name: max(-config.max_fit_log_odds, config.fit_weight * (value - best)) for name, value in raw.items()
    }


def outline_log_likelihoods(fits: list[OutlineTypeFit]) -> dict[str, float]:
    """Each type's outline log-likelihood (nats, ≤ 0: relative to the best, as the outline stage
    scored it); a type fitted twice keeps its better fit."""
    out: dict[str, float] = {}
    for fit in fits:
        value = min(0.0, float(fit.log_likelihood)) if math.isfinite(fit.log_likelihood) else -math.inf
        out[fit.class_name] = max(out.get(fit.class_name, -math.inf), value)
    return {name: value for name, value in out.items() if math.isfinite(value)}


@dataclass
class TypeBelief:
    """The log-weights over classes (``types``) and wing states (``wings``, empty until one is
    measured) of one track; see the module doc."""

    config: TypeBeliefConfig = field(default_factory=TypeBeliefConfig)
    types: dict[str, float] = field(default_factory=dict)
    wings: dict[str, float] = field(default_factory=dict)

    @classmethod
    def start(cls, class_name: str, config: TypeBeliefConfig | None = None) -> TypeBelief:
        """A uniform belief over the aircraft types when ``class_name`` is one, else over it alone."""
        names = aircraft_classes() if class_name in aircraft_classes() else [class_name]
        return cls(config or TypeBeliefConfig(), {name: 0.0 for name in names})

    # --- evidence ----------------------------------------------------------------------------
    def observe(self, evidence: list[TypeEvidence], wings: list[str] | None = None) -> None:
        """One measured time step: forget, then add the step's ``evidence`` (one per detection of
        the track) and measured ``wings`` states."""
        cfg = self.config
        self.types = {name: cfg.forgetting * w for name, w in self.types.items()}
        self.wings = {name: cfg.forgetting * w for name, w in self.wings.items()}
        votes = [vote for item in evidence for vote in item.votes]
        for name, confidence in votes:
            self._admit(name)
            gain = float(np.clip(confidence, 0.0, 1.0)) * cfg.detector_log_odds / len(votes)
            self.types[name] += gain
        fitted = [item for item in evidence if len(item.fits) > 1]
        for item in fitted:
            self._add_fit(fit_log_likelihoods(list(item.fits), cfg), 1.0 / len(fitted))
        outlined = [item for item in evidence if len(item.outline_fits) > 1]
        for item in outlined:
            self._add_fit(outline_log_likelihoods(list(item.outline_fits)), 1.0 / len(outlined))
        states = [state for state in wings or [] if state in WINGS]
        if states and not self.wings:
            self.wings = {state: 0.0 for state in WINGS}
        for state in states:
            self.wings[state] += cfg.wing_log_odds / len(states)

    def absorb(self, other: TypeBelief) -> None:
        """Take in the evidence of another track of the same aircraft (log-weights add)."""
        for name, weight in other.types.items():
            self._admit(name)
            self.types[name] += weight
        if other.wings:
            self.wings = {state: self.wings.get(state, 0.0) + other.wings[state] for state in WINGS}

    def _admit(self, name: str) -> None:
        """A class seen for the first time enters as unlikely as the least likely one so far."""
        if name not in self.types:
            self.types[name] = min(self.types.values(), default=0.0)

    def _add_fit(self, log_likelihood: dict[str, float], scale: float) -> None:
        """Bayes' rule among the fitted types only: their total probability is kept."""
        names = [name for name in log_likelihood if name in self.types]
        if len(names) < 2:
            return
        before = np.array([self.types[name] for name in names])
        after = before + scale * np.array([log_likelihood[name] for name in names])
        after += logsumexp(before) - logsumexp(after)
        for name, value in zip(names, after, strict=True):
            self.types[name] = float(value)

    # --- reading -----------------------------------------------------------------------------
    def probabilities(self) -> dict[str, float]:
        """Class → probability (sums to 1)."""
        names = sorted(self.types)
        return dict(zip(names, softmax([self.types[name] for name in names]).tolist(), strict=True))

    def best(self) -> tuple[str, float]:
        """The most probable class and its probability (ties: the first name)."""
        probabilities = self.probabilities()
        name = min(probabilities, key=lambda n: (-probabilities[n], n))
        return name, probabilities[name]

    def best_wings(self) -> tuple[Wings, float] | None:
        """The most probable wing state and its probability; None before one is measured."""
        if not self.wings:
            return None
        probabilities = softmax([self.wings[state] for state in WINGS])
        index = int(np.argmax(probabilities))
        return WINGS[index], float(probabilities[index])

    def candidates(self) -> list[str]:
        """The types for the solver to fit: the best alone when its probability is at least
        ``unsure_below``, else every type at ``candidate_min_probability`` or more (best first)."""
        name, probability = self.best()
        if probability >= self.config.unsure_below:
            return [name]
        probabilities = self.probabilities()
        rivals = [n for n, p in probabilities.items() if p >= self.config.candidate_min_probability]
        return sorted(rivals, key=lambda n: (-probabilities[n], n))
