"""Matching against a brute-force reference, and the gate and class rules (SPEC 5)."""

from __future__ import annotations

import doctest
import itertools

import numpy as np
import pytest

from patriot.evaluation import matching
from patriot.evaluation.matching import match_frame, planar_distances
from patriot.records import DeckPose


def brute_force(truth, estimates, gate_m):
    """Best (most pairs, then least total distance) partial matching, by enumerating all of them."""
    distance = planar_distances(truth, estimates)
    slots = list(range(len(estimates))) + [None] * len(truth)
    best_key, best_pairs = (0, 0.0), []
    for choice in set(itertools.permutations(slots, len(truth))):
        pairs = [(i, j) for i, j in enumerate(choice) if j is not None]
        if any(truth[i].class_name != estimates[j].class_name or distance[i, j] > gate_m for i, j in pairs):
            continue
        key = (-len(pairs), sum(distance[i, j] for i, j in pairs))
        if key < best_key or (key == best_key and not best_pairs):
            best_key, best_pairs = key, sorted(pairs)
    return best_key, best_pairs


def random_poses(rng, n, prefix):
    return [
        DeckPose(f"{prefix}{k}", str(rng.choice(["fa18", "person"])), *rng.uniform(0, 9, 2), 0.0)
        for k in range(n)
    ]


def test_matches_brute_force_on_random_small_frames(rng):
    for _ in range(150):
        truth = random_poses(rng, int(rng.integers(0, 5)), "t")
        estimates = random_poses(rng, int(rng.integers(0, 5)), "e")
        pairs = match_frame(truth, estimates, gate_m=4.0)
        (negative_count, total), reference = brute_force(truth, estimates, 4.0)
        distance = planar_distances(truth, estimates)
        assert len(pairs) == -negative_count
        assert sum(distance[i, j] for i, j in pairs) == pytest.approx(total, abs=1e-9)
        assert pairs == reference  # ties have probability zero with random positions


def test_takes_more_pairs_over_a_shorter_total():
    # The nearest pair (T0-E0, 3 m) alone is shorter than T0-E1 + T1-E0 (4 m + 3 m), but two
    # matches beat one: a greedy or plain min-distance matcher would miss T1.
    truth = [DeckPose("T0", "fa18", 0, 0, 0), DeckPose("T1", "fa18", 6, 0, 0)]
    estimates = [DeckPose("E0", "fa18", 3, 0, 0), DeckPose("E1", "fa18", -4, 0, 0)]
    assert match_frame(truth, estimates) == [(0, 1), (1, 0)]


def test_gate_is_inclusive_and_applies():
    truth = [DeckPose("T", "fa18", 100, 0, 0)]
    assert match_frame(truth, [DeckPose("E", "fa18", 103, 4, 0)]) == [(0, 0)]  # exactly 5 m
    assert match_frame(truth, [DeckPose("E", "fa18", 105.01, 0, 0)]) == []
    assert match_frame(truth, [DeckPose("E", "fa18", 107, 0, 0)], gate_m=8.0) == [(0, 0)]


def test_class_must_agree_even_when_close():
    truth = [DeckPose("T", "fa18", 0, 0, 0), DeckPose("P", "person", 0.5, 0, None)]
    estimates = [DeckPose("E", "person", 0.1, 0, None)]
    assert match_frame(truth, estimates) == [(1, 0)]
    assert match_frame(truth[:1], estimates) == []


def test_yaw_plays_no_part_and_empty_frames():
    truth = [DeckPose("T", "fa18", 0, 0, 0)]
    assert match_frame(truth, [DeckPose("E", "fa18", 0.2, 0, 179.0)]) == [(0, 0)]
    assert match_frame(truth, [DeckPose("E", "fa18", 0.2, 0, None)]) == [(0, 0)]
    assert match_frame([], truth) == []
    assert match_frame(truth, []) == []


def test_docstring_example():
    assert doctest.testmod(matching).failed == 0


def test_gated_assignment_with_negative_costs_still_maximises_pairs():
    cost = np.array([[-10.0, 1.0], [5.0, np.inf]])
    allowed = np.array([[True, True], [True, False]])
    assert matching.gated_assignment(cost, allowed) == [(0, 1), (1, 0)]
