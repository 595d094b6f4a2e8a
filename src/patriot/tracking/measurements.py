"""What a pose filter is updated with (:mod:`patriot.tracking.filters`): a solved pose, or the
keypoint pixels of an asset no pose could be solved for, with the innovation of those pixels and
the Huber weights of their residuals."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


@dataclass
class PoseMeasurement:
    """One measured pose for a filter: deck position in metres, yaw in radians or None.

    ``covariance`` is the (3, 3) covariance of (x, y, yaw); only ``[:2, :2]`` is used when
    ``yaw_rad`` is None.
    """

    x: float
    y: float
    yaw_rad: float | None
    covariance: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        self.covariance = np.asarray(self.covariance, dtype=float).reshape(3, 3)


@dataclass
class ProjectionMeasurement:
    """Keypoint pixels of one asset (any cameras) and the model that predicts them from its pose.

    pixels: (m, 2) measured pixels; sigma_px: (m,) their σ per coordinate, pixels; project: pose
    (3,) (x m, y m, yaw rad) → (predicted pixels (m, 2), their Jacobian d pixels / d pose (2m, 3),
    rows ordered u₀, v₀, u₁, v₁, ...).
    """

    pixels: np.ndarray
    sigma_px: np.ndarray
    project: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

    def __post_init__(self) -> None:
        self.pixels = np.asarray(self.pixels, dtype=float).reshape(-1, 2)
        self.sigma_px = np.broadcast_to(np.asarray(self.sigma_px, dtype=float), (len(self.pixels),)).copy()


def huber_weights(standardized: np.ndarray, k: float) -> np.ndarray:
    """(m,) Huber weights of (m,) standardized residual norms: 1 within ``k``, ``k / e`` beyond
    (the IRLS weights of Huber's loss; ``k`` = 0 gives 1 everywhere)."""
    e = np.abs(np.asarray(standardized, dtype=float))
    if k <= 0:
        return np.ones_like(e)
    return np.where(e <= k, 1.0, k / np.maximum(e, 1e-12))


def projection_innovation(
    mean: np.ndarray, covariance: np.ndarray, measurement: ProjectionMeasurement
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At the pose ``mean`` (3,) with ``covariance`` (3, 3): the innovation (2m,) px, its covariance
    S = H·P·Hᵀ + R (2m, 2m) and H (2m, 3)."""
    predicted, jacobian = measurement.project(np.asarray(mean, dtype=float))
    innovation = (measurement.pixels - predicted).reshape(-1)
    noise = np.diag(np.repeat(measurement.sigma_px**2, 2))
    return innovation, jacobian @ covariance @ jacobian.T + noise, jacobian
