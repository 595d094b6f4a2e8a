"""Per-frame matching of estimated poses to ground truth (SPEC 5).

A pair (truth i, estimate j) is allowed when both have the same class and their reference points
are at most ``gate_m`` apart on the deck plane. Among the allowed pairs the matching takes as many
pairs as possible and, among those, the least total planar distance — the CLEAR-MOT rule that
py-motmetrics uses. It is solved with SciPy's Hungarian method
(:func:`scipy.optimize.linear_sum_assignment`); disallowed pairs get a cost larger than any sum of
allowed ones, so the solver never trades a match for a shorter total.

>>> from patriot.records import DeckPose
>>> truth = [DeckPose("A", "fa18", 0.0, 0.0, 0.0), DeckPose("B", "fa18", 10.0, 0.0, 0.0)]
>>> estimates = [DeckPose("0", "fa18", 9.5, 0.2, 1.0)]
>>> match_frame(truth, estimates)
[(1, 0)]
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from patriot.records import DeckPose


def planar_distances(truth: Sequence[DeckPose], estimates: Sequence[DeckPose]) -> np.ndarray:
    """(n_truth, n_estimates) planar distances in metres between the reference points."""
    truth_xy = np.array([[p.x, p.y] for p in truth], dtype=float).reshape(-1, 2)
    estimate_xy = np.array([[p.x, p.y] for p in estimates], dtype=float).reshape(-1, 2)
    return np.linalg.norm(truth_xy[:, None, :] - estimate_xy[None, :, :], axis=2)


def gated_assignment(cost: np.ndarray, allowed: np.ndarray) -> list[tuple[int, int]]:
    """Most allowed (row, column) pairs, then least total ``cost``; (m, n) arrays in, pairs out.

    Solved with :func:`scipy.optimize.linear_sum_assignment`; a disallowed pair costs more than all
    allowed pairs together, so it only fills slots that no allowed pair could take.
    """
    cost = np.asarray(cost, dtype=float)
    allowed = np.asarray(allowed, dtype=bool) & np.isfinite(cost)
    if cost.size == 0 or not allowed.any():
        return []
    forbidden_cost = 2.0 * float(np.abs(cost[allowed]).sum()) + 1.0
    rows, cols = linear_sum_assignment(np.where(allowed, cost, forbidden_cost))
    return sorted((int(i), int(j)) for i, j in zip(rows, cols, strict=True) if allowed[i, j])


def match_frame(
    truth: Sequence[DeckPose], estimates: Sequence[DeckPose], gate_m: float = 5.0
) -> list[tuple[int, int]]:
    """Match one frame's estimates to its truth.

    Returns (truth index, estimate index) pairs, sorted by truth index. Unmatched truth is a miss,
    an unmatched estimate a false positive. Yaw plays no part in the matching.
    """
    if not truth or not estimates:
        return []
    distance = planar_distances(truth, estimates)
    same_class = np.array([[t.class_name == e.class_name for e in estimates] for t in truth])
    return gated_assignment(distance, same_class & (distance <= gate_m))
