"""Track ↔ detection association on the deck plane: gated costs and the Hungarian method.

The cost of pairing a track's predicted pose with a detection is the normalized squared error
``(d / gate_m)^2 + (dyaw / gate_deg)^2`` (d: deck distance in metres, dyaw: wrapped heading
difference in degrees, left out when either heading is unknown). A pair is allowed only for the same
class (or kind: ``association_cost``'s ``kind``), ``dyaw <= gate_deg`` and ``d <= gate``, where the
distance gate widens with the track's uncertainty: ``gate = clip(gate_sigmas * sqrt(largest
eigenvalue of the position covariance), gate_m, max_gate_m)``, so a track coasting through an
occlusion is found again where it went. Given the detections' measurement covariances, the
covariance is the innovation's, track plus measurement (the chi-square gate of a Kalman filter):
a detection known only to metres is then not gated out by a track known to centimetres.

Both gates also widen with the time the track has gone unmeasured (``unseen_s``: one time step
for a track measured at the previous step): by ``speed_mps`` and ``yaw_rate_dps`` per second,
what an asset can do that its motion model does not predict (start, stop, begin or end a turn).
At 5 time steps a second that adds a metre and a few degrees; at one step every two seconds, as a
slow live loop runs, it keeps a taxiing aircraft that stopped turning between two steps, and a
tentative track (no covariance: its velocity is a guess) can still be confirmed by the next
sighting of an aircraft that moved several metres. The assignment itself is
``scipy.optimize.linear_sum_assignment``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from patriot.assets import own_kind
from patriot.records import DeckPose, wrap_deg

_FORBIDDEN = 1e9  # finite stand-in for a gated-out pair, so the assignment always exists


def position_sigma_m(covariance: np.ndarray) -> float:
    """The larger standard deviation [m] of a covariance's (x, y) block ((2, 2) or (3, 3) pose)."""
    block = np.asarray(covariance, dtype=float)[:2, :2]
    return math.sqrt(max(float(np.linalg.eigvalsh(block)[-1]), 0.0))


@dataclass
class Gate:
    """Association gates: distance in metres (base, per-sigma growth, cap), heading in degrees,
    and their growth per second unmeasured (module doc)."""

    gate_m: float = 3.0
    gate_deg: float = 45.0
    gate_sigmas: float = 4.0
    max_gate_m: float = 12.0
    speed_mps: float = 0.0
    yaw_rate_dps: float = 0.0

    def distance_gate(
        self,
        position_covariance: np.ndarray | None,
        measurement_covariance: np.ndarray | None = None,
        unseen_s: float = 0.0,
    ) -> float:
        """The distance gate in metres for a track with this (2, 2) position covariance [m²]
        (None: a tentative track), unmeasured for ``unseen_s`` seconds and, when given, a detection
        with this measurement covariance (its [:2, :2] block is added)."""
        cap = max(self.max_gate_m, self.gate_m)
        base = min(self.gate_m + self.speed_mps * max(unseen_s, 0.0), cap)
        if position_covariance is None:
            return float(base)
        covariance = np.asarray(position_covariance, dtype=float)[:2, :2]
        if measurement_covariance is not None:
            covariance = covariance + np.asarray(measurement_covariance, dtype=float)[:2, :2]
        grown = self.gate_sigmas * position_sigma_m(covariance)
        return float(np.clip(grown, base, cap))

    def heading_gate(self, unseen_s: float = 0.0) -> float:
        """The heading gate in degrees for a track unmeasured for ``unseen_s`` seconds (≤ 180)."""
        return float(min(self.gate_deg + self.yaw_rate_dps * max(unseen_s, 0.0), 180.0))


@dataclass
class Assignment:
    """Result of :func:`assign`: matched (row, column) pairs and what was left on each side."""

    matches: list[tuple[int, int]]
    unmatched_rows: list[int]
    unmatched_cols: list[int]


def association_cost(
    tracks: list[DeckPose],
    detections: list[DeckPose],
    gate: Gate,
    kind: Callable[[str], str] | None = None,
    measurement_covariances: list[np.ndarray] | None = None,
    unseen_s: list[float] | None = None,
) -> np.ndarray:
    """(n_tracks, n_detections) cost matrix (module doc); ``inf`` where the pair is gated out.

    tracks: predicted track poses (their ``covariance`` [:2, :2] widens the gate when given).
    kind: maps a class name to what must agree between a track and a detection (default: the
    class itself; the tracker maps every aircraft type to one kind, as detectors confuse them).
    measurement_covariances: one (2, 2) or (3, 3) covariance per detection [m², rad²], added to the
    track's for the distance gate (module doc); None: the track's alone.
    unseen_s: per track, the seconds since it was last measured (the gates grow with it); None: 0.
    """
    kind = kind or own_kind
    if measurement_covariances is not None and len(measurement_covariances) != len(detections):
        raise ValueError("association_cost: need one measurement covariance per detection")
    if unseen_s is not None and len(unseen_s) != len(tracks):
        raise ValueError("association_cost: need one unseen time per track")
    n_tracks, n_detections = len(tracks), len(detections)
    if not (n_tracks and n_detections):
        return np.full((n_tracks, n_detections), np.inf)
    # every pair at once (numpy broadcasting over (tracks, detections)): a crowded deck's hundred
    # tracks and detections are ten thousand pairs a step, too many for a loop in Python
    unseen = np.zeros(n_tracks) if unseen_s is None else np.maximum(np.asarray(unseen_s, dtype=float), 0.0)
    cap = max(gate.max_gate_m, gate.gate_m)
    base = np.minimum(gate.gate_m + gate.speed_mps * unseen, cap)[:, None]
    track_cov = np.zeros((n_tracks, 2, 2))
    known = np.array([track.covariance is not None for track in tracks])
    for row, track in enumerate(tracks):
        if known[row]:
            track_cov[row] = np.asarray(track.covariance, dtype=float)[:2, :2]
    pair_cov = np.broadcast_to(track_cov[:, None], (n_tracks, n_detections, 2, 2))
    if measurement_covariances is not None:
        noise = np.array([np.asarray(c, dtype=float)[:2, :2] for c in measurement_covariances])
        pair_cov = pair_cov + noise[None]
    grown = gate.gate_sigmas * np.sqrt(np.maximum(_largest_eigenvalue(pair_cov), 0.0))
    distance_gate = np.where(known[:, None], np.clip(grown, base, cap), base)

    track_xy = np.array([[track.x, track.y] for track in tracks], dtype=float)
    detection_xy = np.array([[d.x, d.y] for d in detections], dtype=float)
    distance = np.hypot(*(detection_xy[None] - track_xy[:, None]).transpose(2, 0, 1))
    kinds = {name: kind(name) for name in {p.class_name for p in [*tracks, *detections]}}
    same_kind = (
        np.array([kinds[t.class_name] for t in tracks])[:, None]
        == np.array([kinds[d.class_name] for d in detections])[None]
    )
    value = (distance / gate.gate_m) ** 2
    allowed = same_kind & (distance <= distance_gate)

    track_yaw = np.array([np.nan if t.yaw_deg is None else t.yaw_deg for t in tracks], dtype=float)
    detection_yaw = np.array([np.nan if d.yaw_deg is None else d.yaw_deg for d in detections], dtype=float)
    both = np.isfinite(track_yaw)[:, None] & np.isfinite(detection_yaw)[None]
    difference = np.nan_to_num(detection_yaw[None] - track_yaw[:, None])
    heading_error = np.abs(wrap_deg(difference))  # wrapped to [0, 180]
    heading_gate = np.minimum(gate.gate_deg + gate.yaw_rate_dps * unseen, 180.0)[:, None]
    allowed &= ~both | (heading_error <= heading_gate)
    value = value + np.where(both, (heading_error / gate.gate_deg) ** 2, 0.0)
    return np.where(allowed, value, np.inf)


def _largest_eigenvalue(covariance: np.ndarray) -> np.ndarray:
    """The larger eigenvalue of each symmetric (..., 2, 2) matrix, in closed form."""
    a, b, d = (
        covariance[..., 0, 0],
        0.5 * (covariance[..., 0, 1] + covariance[..., 1, 0]),
        covariance[..., 1, 1],
    )
    return 0.5 * (a + d) + np.sqrt(0.25 * (a - d) ** 2 + b**2)


def assign(cost: np.ndarray) -> Assignment:
    """Minimum-cost one-to-one assignment (Hungarian, SciPy) ignoring ``inf`` (gated-out) pairs."""
    cost = np.asarray(cost, dtype=float)
    n_rows, n_cols = cost.shape
    matches: list[tuple[int, int]] = []
    if n_rows and n_cols:
        rows, cols = linear_sum_assignment(np.where(np.isfinite(cost), cost, _FORBIDDEN))
        matches = [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if np.isfinite(cost[r, c])]
    matched_rows = {r for r, _ in matches}
    matched_cols = {c for _, c in matches}
    return Assignment(
        matches=matches,
        unmatched_rows=[r for r in range(n_rows) if r not in matched_rows],
        unmatched_cols=[c for c in range(n_cols) if c not in matched_cols],
    )
