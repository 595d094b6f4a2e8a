"""Gated costs and the Hungarian assignment, against brute force over all pairings."""

from __future__ import annotations

import itertools
import math

import numpy as np

from patriot.records import DeckPose
from patriot.tracking.association import Gate, assign, association_cost


def brute_force(cost: np.ndarray) -> tuple[int, float]:
    """Most pairs, then least total cost, over every partial one-to-one pairing of finite entries."""
    n_rows, n_cols = cost.shape
    best = (0, 0.0)
    for k in range(1, min(n_rows, n_cols) + 1):
        for rows in itertools.combinations(range(n_rows), k):
            for cols in itertools.permutations(range(n_cols), k):
                values = [cost[r, c] for r, c in zip(rows, cols, strict=True)]
                if all(np.isfinite(values)):
                    candidate = (k, -sum(values))
                    best = max(best, candidate)
    return best[0], -best[1]


def test_assignment_matches_brute_force(rng):
    for _ in range(60):
        cost = rng.uniform(0, 2, size=(int(rng.integers(1, 5)), int(rng.integers(1, 5))))
        cost[rng.uniform(size=cost.shape) < 0.4] = np.inf
        result = assign(cost)
        pairs, total = brute_force(cost)
        assert len(result.matches) == pairs
        assert math.isclose(sum(cost[r, c] for r, c in result.matches), total, abs_tol=1e-12)
        assert sorted(result.unmatched_rows + [r for r, _ in result.matches]) == list(range(cost.shape[0]))
        assert sorted(result.unmatched_cols + [c for _, c in result.matches]) == list(range(cost.shape[1]))
    empty = assign(np.zeros((0, 3)))
    assert empty.matches == [] and empty.unmatched_cols == [0, 1, 2]


def test_cost_gates_by_class_distance_heading_and_uncertainty():
    gate = Gate(gate_m=3.0, gate_deg=45.0, gate_sigmas=4.0, max_gate_m=12.0)
    track = DeckPose("T001", "fa18", 100.0, 0.0, 0.0, covariance=None)
    detections = [
        DeckPose("a", "fa18", 102.0, 0.0, 10.0),  # inside
        DeckPose("b", "fa18", 103.5, 0.0, 0.0),  # too far
        DeckPose("c", "fa18", 100.5, 0.0, 60.0),  # heading off by more than the gate
        DeckPose("d", "person", 100.0, 0.0, None),  # other class
        DeckPose("e", "fa18", 101.0, 0.0, None),  # no heading: distance only
    ]
    cost = association_cost([track], detections, gate)[0]
    assert math.isclose(cost[0], (2 / 3) ** 2 + (10 / 45) ** 2)
    assert np.isinf(cost[1]) and np.isinf(cost[2]) and np.isinf(cost[3])
    assert math.isclose(cost[4], (1 / 3) ** 2)
    # an uncertain (coasting) track has a wider distance gate, up to the cap
    track.covariance = np.diag([4.0, 1.0, 0.01])  # sigma 2 m along x: gate 8 m
    widened = association_cost([track], [DeckPose("f", "fa18", 107.0, 0.0, 0.0)], gate)[0, 0]
    assert math.isclose(widened, (7 / 3) ** 2)
    track.covariance = np.diag([100.0, 1.0, 0.01])
    assert np.isinf(association_cost([track], [DeckPose("g", "fa18", 113.0, 0.0, 0.0)], gate)[0, 0])


def test_the_gate_adds_the_detections_measurement_covariance():
    gate = Gate(gate_m=3.0, gate_deg=45.0, gate_sigmas=4.0, max_gate_m=12.0)
    track = DeckPose("T001", "fa18", 100.0, 0.0, 0.0, covariance=np.diag([0.25, 0.25, 0.01]))  # σ 0.5 m
    far = DeckPose("a", "fa18", 107.0, 0.0, 0.0)
    assert np.isinf(association_cost([track], [far], gate)[0, 0])  # gate max(3, 4 × 0.5) m
    noise = [np.diag([4.0, 0.04, 0.01])]  # σ 2 m along x: gate 4 × sqrt(0.25 + 4) = 8.2 m
    assert math.isclose(
        association_cost([track], [far], gate, measurement_covariances=noise)[0, 0], (7 / 3) ** 2
    )
    beyond = DeckPose("b", "fa18", 108.5, 0.0, 0.0)
    assert np.isinf(association_cost([track], [beyond], gate, measurement_covariances=noise)[0, 0])
    # the cap holds, and a track without a covariance (tentative) keeps the base gate
    wide = [np.diag([100.0, 100.0, 0.01])]
    assert np.isinf(
        association_cost(
            [track], [DeckPose("c", "fa18", 112.5, 0.0, 0.0)], gate, measurement_covariances=wide
        )[0, 0]
    )
    track.covariance = None
    assert np.isinf(
        association_cost(
            [track], [DeckPose("d", "fa18", 103.5, 0.0, 0.0)], gate, measurement_covariances=wide
        )[0, 0]
    )
