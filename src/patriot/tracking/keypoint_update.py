"""Tracks updated from keypoints no pose was solved from: reprojection residuals of the prediction.

An aircraft abeam the island shows one to three keypoints per camera: too few for a pose solve
(:mod:`patriot.geometry.deck_pose` needs four), yet each keypoint's pixel is two equations on the
track's (x, y, yaw). Here those keypoints (:class:`patriot.records.KeypointMeasurement`) are

1. **projected**: the track's type's model keypoints (:mod:`patriot.assets`, its wing model) at a
   pose (x, y, yaw) on the deck, through the camera (:func:`patriot.geometry.pose.project_rows`,
   the model of ``cv2.projectPoints``), with the analytic Jacobian d pixel / d (x, y, yaw);
2. **associated**: per camera, measurements ↔ established aircraft tracks (Hungarian,
   ``scipy.optimize.linear_sum_assignment``) on the normalized innovation squared
   νᵀS⁻¹ν of the predicted keypoints, gated at the chi-square quantile of ``1 − false_alarm``
   with 2n degrees of freedom (n keypoints); keypoints behind the camera gate the pair out. The
   track's covariance in S is widened, as the deck gates are (:mod:`patriot.tracking.association`),
   by what an asset can do that its motion model does not predict (``gate_speed_mps`` and
   ``gate_yaw_rate_dps`` per second unmeasured): a track known to centimetres would otherwise gate
   out its own aircraft's keypoints the moment it slows or changes its turn, and coast from then on;
3. **fused** into the track: one iterated extended Kalman update per track with every camera's
   keypoints stacked, robust to a stray keypoint by Huber weights
   (:meth:`patriot.tracking.filters.ConstantVelocityPoseFilter.update_projection`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2

from patriot.geometry.pose import KeypointObservation, ObservationRows, project_rows
from patriot.tracking.keypoint_measurement import KeypointMeasurement
from patriot.tracking.measurements import ProjectionMeasurement, projection_innovation

_FORBIDDEN = 1e9  # finite stand-in for a gated-out pair


def project_model_keypoints(
    measurements: list[KeypointMeasurement], model_points: np.ndarray, pose: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The measured keypoints of ``model_points`` (17, 3) (model frame, metres) at ``pose`` (3,)
    (x m, y m, yaw rad) in each measurement's camera, stacked in order.

    Returns pixels (m, 2), depth (m,) metres (≤ 0: behind the camera) and the Jacobian
    d pixels / d pose (2m, 3), rows u₀, v₀, u₁, v₁, ...: the camera's d pixel / d X_deck
    (:func:`project_rows`) times d X_deck / d (x, y, yaw) of X = R_z(yaw)·M + (x, y, 0).
    """
    x, y, yaw = (float(v) for v in pose)
    observations = [
        KeypointObservation(m.camera, np.zeros((len(model_points), 2)), _weights(m, len(model_points)))
        for m in measurements
    ]
    rows = ObservationRows.stack(observations)
    order = np.concatenate([m.keypoint_index for m in measurements])
    # ObservationRows keeps each camera's keypoints in index order: map the measured order onto it
    starts = np.cumsum([0] + [len(m.keypoint_index) for m in measurements])
    rank = np.concatenate(
        [starts[i] + np.argsort(np.argsort(m.keypoint_index)) for i, m in enumerate(measurements)]
    )
    rows = rows.take(rank)
    model = np.asarray(model_points, dtype=float)[order]
    c, s = math.cos(yaw), math.sin(yaw)
    deck = np.column_stack(
        [c * model[:, 0] - s * model[:, 1] + x, s * model[:, 0] + c * model[:, 1] + y, model[:, 2]]
    )
    pixels, depth, d_pixel_d_deck = project_rows(rows, deck)
    d_deck_d_pose = np.zeros((len(deck), 3, 3))
    d_deck_d_pose[:, 0, 0] = d_deck_d_pose[:, 1, 1] = 1.0
    d_deck_d_pose[:, 0, 2] = -s * model[:, 0] - c * model[:, 1]
    d_deck_d_pose[:, 1, 2] = c * model[:, 0] - s * model[:, 1]
    jacobian = (d_pixel_d_deck @ d_deck_d_pose).reshape(-1, 3)
    return pixels, depth, jacobian


def _weights(measurement: KeypointMeasurement, k: int) -> np.ndarray:
    if measurement.keypoint_index.max() >= k:
        raise ValueError(f"keypoint index outside the model's {k} keypoints")
    weights = np.zeros(k)
    weights[measurement.keypoint_index] = 1.0
    return weights


def projection_measurement(
    measurements: list[KeypointMeasurement], model_points: np.ndarray
) -> ProjectionMeasurement:
    """The stacked keypoints of ``measurements`` (one track's, any cameras) as a filter measurement."""

    def project(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pixels, _, jacobian = project_model_keypoints(measurements, model_points, pose)
        return pixels, jacobian

    return ProjectionMeasurement(
        pixels=np.concatenate([m.pixels for m in measurements]),
        sigma_px=np.concatenate([m.sigma_px for m in measurements]),
        project=project,
    )


@dataclass(frozen=True)
class TrackPrediction:
    """What association needs of one track: its index, predicted pose (3,) (x m, y m, yaw rad),
    the (3, 3) covariance to gate with (the pose's, widened: :func:`gate_covariance`) and its
    model keypoints (17, 3) (its type and wing model)."""

    index: int
    pose: np.ndarray
    covariance: np.ndarray
    model_points: np.ndarray


def gate_covariance(
    covariance: np.ndarray, unseen_s: float, speed_mps: float, yaw_rate_dps: float
) -> np.ndarray:
    """A track's (3, 3) pose covariance (x m, y m, yaw rad) plus what it may have done unpredicted
    in ``unseen_s`` seconds: (speed × unseen)² on x and y, (yaw rate × unseen)² on the yaw."""
    slack = np.array([speed_mps * unseen_s, speed_mps * unseen_s, math.radians(yaw_rate_dps) * unseen_s])
    return np.asarray(covariance, dtype=float) + np.diag(slack**2)


def keypoint_nis(track: TrackPrediction, measurement: KeypointMeasurement) -> float:
    """Normalized innovation squared of ``measurement`` at the track's prediction (inf when a
    keypoint would be behind the camera)."""
    _, depth, _ = project_model_keypoints([measurement], track.model_points, track.pose)
    if np.any(depth <= 0):
        return math.inf
    innovation, innovation_cov, _ = projection_innovation(
        track.pose, track.covariance, projection_measurement([measurement], track.model_points)
    )
    try:
        value = float(innovation @ np.linalg.solve(innovation_cov, innovation))
    except np.linalg.LinAlgError:
        return math.inf
    return value if math.isfinite(value) else math.inf


def associate_keypoints(
    tracks: list[TrackPrediction], measurements: list[KeypointMeasurement], false_alarm: float
) -> dict[int, list[int]]:
    """Track index → the indices of the measurements it takes (module doc, step 2): at most one per
    camera per track, each within the chi-square gate of ``1 − false_alarm``."""
    taken: dict[int, list[int]] = {}
    by_camera: dict[str, list[int]] = {}
    for index, measurement in enumerate(measurements):
        by_camera.setdefault(measurement.camera.name, []).append(index)
    for columns in by_camera.values():
        cost = np.full((len(tracks), len(columns)), math.inf)
        for row, track in enumerate(tracks):
            for col, index in enumerate(columns):
                measurement = measurements[index]
                value = keypoint_nis(track, measurement)
                if value <= chi2.ppf(1.0 - false_alarm, 2 * len(measurement.keypoint_index)):
                    cost[row, col] = value
        if not np.isfinite(cost).any():
            continue
        rows, cols = linear_sum_assignment(np.where(np.isfinite(cost), cost, _FORBIDDEN))
        for row, col in zip(rows, cols, strict=True):
            if np.isfinite(cost[row, col]):
                taken.setdefault(tracks[row].index, []).append(columns[col])
    return taken
