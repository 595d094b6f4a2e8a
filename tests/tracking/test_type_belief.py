"""The type belief: detector votes and keypoint fits weighed over time, with forgetting."""

from __future__ import annotations

import math

import numpy as np
import pytest

from patriot.records import DeckPose, OutlineTypeFit, TypeEvidence, TypeFit
from patriot.tracking import DeckTracker, TrackerConfig
from patriot.tracking.type_belief import TypeBelief, TypeBeliefConfig, fit_log_likelihoods

VOTE = TypeEvidence(votes=(("fa18", 1.0),))


def log_odds(belief: TypeBelief, a: str, b: str) -> float:
    p = belief.probabilities()
    return math.log(p[a] / p[b])


def fit(class_name: str, residuals_px, wings: str = "folded") -> TypeFit:
    residuals = np.asarray(residuals_px, float)
    return TypeFit(class_name, wings, tuple(residuals), float(np.sqrt(np.mean(residuals**2))), len(residuals))


def test_steady_votes_follow_the_geometric_series_of_the_forgetting():
    """n steps of one full-confidence vote: log-odds E·(1 − λⁿ)/(1 − λ) (E = detector_log_odds,
    λ = forgetting), the closed form of w ← λ·w + E; the other two types stay level."""
    config = TypeBeliefConfig()
    belief = TypeBelief.start("fa18", config)
    for n in range(1, 61):
        belief.observe([VOTE])
        expected = config.detector_log_odds * (1 - config.forgetting**n) / (1 - config.forgetting)
        assert log_odds(belief, "fa18", "e2") == pytest.approx(expected, rel=1e-9)  # float round-off
        assert log_odds(belief, "e2", "mh60") == pytest.approx(0.0, abs=1e-12)


def test_a_reversal_of_the_evidence_turns_the_belief_within_the_forgetting_bound():
    """After the belief saturated on fa18, steady e2 votes turn it over after n steps, the first n
    with λⁿ·L* < E·(1 − λⁿ)/(1 − λ), i.e. λⁿ < ½ for L* = E/(1 − λ): ceil(ln 2 / −ln λ) = 23."""
    config = TypeBeliefConfig()
    belief = TypeBelief.start("fa18", config)
    for _ in range(2000):  # λ^2000 ≈ 1e-27: saturated
        belief.observe([VOTE])
    expected = math.ceil(math.log(2.0) / -math.log(config.forgetting))
    assert expected == 23
    turned = None
    for step in range(1, 100):
        belief.observe([TypeEvidence(votes=(("e2", 1.0),))])
        if belief.best()[0] == "e2":
            turned = step
            break
    assert turned == expected


def test_votes_of_one_step_are_averaged_over_its_cameras():
    """Three cameras agreeing count as much as one (their errors go together); split 2:1 they give
    the named types ⅔ and ⅓ of E."""
    config = TypeBeliefConfig()
    one, three, split = (TypeBelief.start("fa18", config) for _ in range(3))
    one.observe([VOTE])
    three.observe([TypeEvidence(votes=(("fa18", 1.0),) * 3)])
    split.observe([TypeEvidence(votes=(("fa18", 1.0), ("fa18", 1.0), ("e2", 1.0)))])
    assert log_odds(three, "fa18", "mh60") == pytest.approx(log_odds(one, "fa18", "mh60"), rel=1e-12)
    assert log_odds(split, "fa18", "mh60") == pytest.approx(2 / 3 * config.detector_log_odds, rel=1e-12)
    assert log_odds(split, "e2", "mh60") == pytest.approx(1 / 3 * config.detector_log_odds, rel=1e-12)


def test_fit_log_likelihoods_by_hand():
    """σ = the best fit's RMS (2 px); residuals within 3σ count (r/σ)², beyond it 9; × fit_weight;
    capped at −max_fit_log_odds."""
    config = TypeBeliefConfig(fit_weight=0.25, max_fit_log_odds=100.0)
    good = fit("e2", [2.0, -2.0, 2.0, -2.0])  # RMS 2
    poor = fit("fa18", [4.0, 2.0, 20.0, 2.0])  # (r/σ)²: 4, 1, capped 9, 1
    values = fit_log_likelihoods([good, poor], config)
    good_ll, poor_ll = -0.5 * 4.0, -0.5 * (4 + 1 + 9 + 1)
    assert values["e2"] == 0.0
    assert values["fa18"] == pytest.approx(0.25 * (poor_ll - good_ll), rel=1e-12)
    capped = fit_log_likelihoods([good, poor], TypeBeliefConfig(max_fit_log_odds=1.0))
    assert capped["fa18"] == -1.0
    # a type that used fewer keypoints: the missing ones are outliers (9 each)
    short = fit_log_likelihoods([good, fit("mh60", [2.0, 2.0])], config)
    assert short["mh60"] == pytest.approx(0.25 * (-0.5 * (1 + 1 + 9 + 9) - good_ll), rel=1e-12)


def test_fits_move_probability_among_the_fitted_types_only():
    belief = TypeBelief.start("fa18")
    before = belief.probabilities()
    evidence = TypeEvidence(fits=(fit("e2", [1.0] * 17), fit("fa18", [1.0] * 12 + [30.0] * 5)))
    belief.observe([evidence])
    after = belief.probabilities()
    assert after["mh60"] == pytest.approx(before["mh60"], abs=1e-12)  # not fitted: nothing measured
    assert after["e2"] + after["fa18"] == pytest.approx(before["e2"] + before["fa18"], abs=1e-12)
    # 5 outliers at 4.5 nats × 0.25 = 5.6 nats, capped at 3
    assert log_odds(belief, "e2", "fa18") == pytest.approx(belief.config.max_fit_log_odds, rel=1e-9)


def test_decisive_fits_outweigh_a_detector_that_names_the_wrong_type_at_every_step(rng):
    """A folded E-2 the detector calls an F/A-18 (confidence 0.9) at every step, while the F/A-18
    and MH-60 models leave 5 and 8 of 17 keypoints 20 px off: a step adds 0.9·ln 2 = 0.62 nats to
    fa18 and takes 3 (the cap) from each rival, so e2 leads from the first step (log-odds 2.4 over
    fa18, 3 over mh60: p 0.86) and passes 0.9 by the second."""
    belief = TypeBelief.start("fa18")
    for step in range(1, 31):
        e2 = fit("e2", rng.normal(0.0, 2.0, 17))
        fa18 = fit("fa18", np.r_[rng.normal(0.0, 2.0, 12), rng.normal(20.0, 2.0, 5)])
        mh60 = fit("mh60", np.r_[rng.normal(0.0, 2.0, 9), rng.normal(20.0, 2.0, 8)])
        belief.observe([TypeEvidence(votes=(("fa18", 0.9),), fits=(e2, fa18, mh60))])
        name, probability = belief.best()
        assert name == "e2"
        if step >= 2:
            assert probability > 0.9


def test_the_wing_state_is_believed_once_measured():
    belief = TypeBelief.start("fa18")
    assert belief.best_wings() is None
    belief.observe([VOTE], ["folded"])
    state, probability = belief.best_wings()
    assert state == "folded"
    assert probability == pytest.approx(4.0 / 5.0, rel=1e-12)  # ln 4 log-odds: 4:1


def test_candidates_are_the_rivals_while_unsure():
    config = TypeBeliefConfig()
    belief = TypeBelief.start("fa18", config)
    assert belief.candidates() == ["e2", "fa18", "mh60"]  # uniform: every type, ties by name
    belief.types = {"fa18": 2.0, "e2": 1.0, "mh60": -3.0}  # p ≈ 0.72, 0.27, 0.005
    assert belief.candidates() == ["fa18", "e2"]
    belief.types = {"fa18": 5.0, "e2": 1.0, "mh60": 0.0}  # p ≈ 0.976
    assert belief.candidates() == ["fa18"]


def test_a_non_aircraft_track_believes_in_its_own_class():
    belief = TypeBelief.start("person")
    belief.observe([TypeEvidence(votes=(("person", 0.9),))])
    assert belief.best() == ("person", 1.0)


@pytest.mark.parametrize(
    "field, value", [("forgetting", 0.0), ("forgetting", 1.5), ("fit_weight", 0.0), ("min_sigma_px", 0.0)]
)
def test_bad_weights_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        TypeBeliefConfig(**{field: value})


def test_tracks_report_their_type_probability_and_ask_for_rivals_while_unsure():
    """A new aircraft track named once is unsure (ln 2 over each rival: ½): its prediction names
    every type for the solver; after 8 agreeing steps (log-odds 4.9, p 0.985) only its own."""
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True))
    (track,) = tracker.update(0.0, [DeckPose("d", "fa18", 100.0, 0.0, 0.0, 1.0)])
    assert track.class_name == "fa18" and track.type_confidence == pytest.approx(0.5, abs=1e-4)
    (ahead,) = tracker.predictions(0.1)
    assert ahead.type_candidates == ("fa18", "e2", "mh60")
    for step in range(1, 8):
        (track,) = tracker.update(step * 0.1, [DeckPose("d", "fa18", 100.0, 0.0, 0.0, 1.0)])
    assert track.type_confidence > TypeBeliefConfig().unsure_below
    (ahead,) = tracker.predictions(0.8)
    assert ahead.type_candidates is None
    (person,) = DeckTracker(TrackerConfig(confirm_at_start=True, lifecycles={})).update(
        0.0, [DeckPose("p", "person", 50.0, 0.0, None, 1.0)]
    )
    assert person.type_confidence is None  # one class: nothing to be unsure of


def outline(class_name: str, log_likelihood: float) -> OutlineTypeFit:
    return OutlineTypeFit(class_name, "folded", 500, 300, 0.4, log_likelihood)


def test_outline_fits_move_probability_among_the_outlined_types_by_their_log_likelihood():
    """One step's outlines, fa18 0 and e2 −3 nats: the log-odds fa18 : e2 move by exactly 3, the
    two keep their total probability, and mh60 (not fitted) keeps its share."""
    belief = TypeBelief.start("fa18")
    before = belief.probabilities()
    belief.observe([TypeEvidence(outline_fits=(outline("fa18", 0.0), outline("e2", -3.0)))])
    after = belief.probabilities()
    assert log_odds(belief, "fa18", "e2") == pytest.approx(3.0, rel=1e-12)  # float round-off
    assert after["mh60"] == pytest.approx(before["mh60"], abs=1e-12)
    assert after["fa18"] + after["e2"] == pytest.approx(before["fa18"] + before["e2"], abs=1e-12)


def test_a_steps_outline_evidence_is_bounded_by_its_worst_fit_and_averaged_over_its_poses():
    """Two poses of one track in a step (two camera groups), one saying e2 −3, the other e2 −1:
    the step moves the log-odds by their mean, 2, never more than the larger, 3; a single outline
    fit (nothing compared) moves nothing; a positive log-likelihood counts as 0 (the best)."""
    belief = TypeBelief.start("fa18")
    belief.observe(
        [
            TypeEvidence(outline_fits=(outline("fa18", 0.0), outline("e2", -3.0))),
            TypeEvidence(outline_fits=(outline("fa18", 0.0), outline("e2", -1.0))),
        ]
    )
    assert log_odds(belief, "fa18", "e2") == pytest.approx(2.0, rel=1e-12)
    alone = TypeBelief.start("fa18")
    alone.observe([TypeEvidence(outline_fits=(outline("e2", -3.0),))])
    assert log_odds(alone, "fa18", "e2") == pytest.approx(0.0, abs=1e-12)
    positive = TypeBelief.start("fa18")
    positive.observe([TypeEvidence(outline_fits=(outline("fa18", 2.0), outline("e2", -1.0)))])
    assert log_odds(positive, "fa18", "e2") == pytest.approx(1.0, rel=1e-12)


def test_steady_outline_evidence_outweighs_a_wrong_detector_within_the_forgetting_bound():
    """A belief saturated on fa18 by the detector (log-odds E/(1 − λ) = 23 nats), then every step
    the detector still says fa18 (+ln 2) while the outlines say e2 by 3 nats: the log-odds
    L ← λ·L + ln 2 − 3 cross 0 at the first n with λⁿ·23.1 < (3 − ln 2)·(1 − λⁿ)/(1 − λ): n = 9."""
    config = TypeBeliefConfig()
    belief = TypeBelief.start("fa18", config)
    for _ in range(2000):
        belief.observe([VOTE])
    level = config.detector_log_odds / (1 - config.forgetting)
    net = 3.0 - config.detector_log_odds
    expected = next(
        n
        for n in range(1, 100)
        if config.forgetting**n * level < net * (1 - config.forgetting**n) / (1 - config.forgetting)
    )
    evidence = TypeEvidence(votes=(("fa18", 1.0),), outline_fits=(outline("fa18", -3.0), outline("e2", 0.0)))
    turned = None
    for step in range(1, 100):
        belief.observe([evidence])
        if belief.best()[0] == "e2":
            turned = step
            break
    assert turned == expected
    assert expected == 9
