"""Synthetic deck trajectories and noisy measurements for the tracker tests."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
import pytest

from patriot.records import DeckPose, wrap_deg


class Trajectory:
    """Piecewise-linear motion through keyframes (t [s], x [m], y [m], yaw [deg]), like SPEC scenarios."""

    def __init__(self, keyframes: Sequence[tuple[float, float, float, float]]) -> None:
        self.keyframes = [tuple(map(float, k)) for k in keyframes]

    def __call__(self, t: float) -> tuple[float, float, float]:
        keys = self.keyframes
        if t <= keys[0][0]:
            return keys[0][1:]
        for (t0, x0, y0, a0), (t1, x1, y1, a1) in itertools.pairwise(keys):
            if t <= t1:
                u = (t - t0) / (t1 - t0)
                return x0 + u * (x1 - x0), y0 + u * (y1 - y0), wrap_deg(a0 + u * wrap_deg(a1 - a0))
        return keys[-1][1:]


def observe(
    rng: np.random.Generator,
    truth: tuple[float, float, float],
    sigma_m: float,
    sigma_deg: float,
    confidence: float = 0.9,
    class_name: str = "fa18",
    detection_id: str = "det",
) -> DeckPose:
    """A noisy measurement of ``truth`` with its (3, 3) covariance of (x, y, yaw [rad])."""
    x, y, yaw = truth
    cov = np.diag([sigma_m**2, sigma_m**2, math.radians(sigma_deg) ** 2])
    noisy = rng.normal(0.0, [sigma_m, sigma_m, sigma_deg])
    return DeckPose(
        detection_id, class_name, x + noisy[0], y + noisy[1], wrap_deg(yaw + noisy[2]), confidence, cov
    )


@pytest.fixture
def trajectory():
    return Trajectory


@pytest.fixture
def measure(rng):
    def _measure(truth, sigma_m=0.2, sigma_deg=0.5, **kwargs):
        return observe(rng, truth, sigma_m, sigma_deg, **kwargs)

    return _measure
