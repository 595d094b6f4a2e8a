"""The encdec covariance calibration (models/encdec.calibrated_sigmas) against SciPy's
distributions: Gaussian errors of a known σ give that σ back, and heavy tails raise it where a
median-based σ would not see them."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from patriot.models.encdec import YAW_CONFIDENCE_FLOOR, calibrated_sigmas


def test_gaussian_errors_of_a_known_sigma_give_it_back():
    rng = np.random.default_rng(3)
    n = 20000
    confidence = rng.uniform(0.2, 1.0, n)
    yaw_sigma, pixel_sigma = 4.0, 2.5
    # the pipeline's model: a crop's yaw σ is yaw_sigma / confidence
    yaw_errors = stats.halfnorm.rvs(scale=yaw_sigma, size=n, random_state=rng) / confidence
    pixel_errors = stats.rayleigh.rvs(scale=pixel_sigma, size=n, random_state=rng)
    sigmas = calibrated_sigmas(yaw_errors, confidence, pixel_errors)
    assert sigmas["yaw_sigma_deg"] == pytest.approx(yaw_sigma, rel=0.03)
    assert sigmas["reference_sigma_px"] == pytest.approx(pixel_sigma, rel=0.03)


def test_heavy_tails_widen_the_sigma_and_confidence_is_floored():
    rng = np.random.default_rng(4)
    n = 20000
    core = stats.halfnorm.rvs(scale=2.0, size=n, random_state=rng)
    tailed = core.copy()
    tailed[: n // 6] = rng.uniform(20.0, 90.0, n // 6)  # one in six far off (flips, misses)
    ones = np.ones(n)
    plain = calibrated_sigmas(core, ones, core)["yaw_sigma_deg"]
    widened = calibrated_sigmas(tailed, ones, core)["yaw_sigma_deg"]
    assert widened > 5 * plain
    # confidences under the floor count as the floor, as the pipeline's covariance does
    tiny = calibrated_sigmas(core, np.full(n, 1e-4), core)["yaw_sigma_deg"]
    assert tiny == pytest.approx(plain * YAW_CONFIDENCE_FLOOR, rel=1e-9)
