"""The angle wraps shared by every module: degrees to (−180, 180], radians to (−π, π]."""

from __future__ import annotations

import math

import numpy as np
import pytest

from patriot.records import wrap_deg, wrap_rad

# angle, its wrap: the ends of the range by hand (−180 goes to +180), others a whole turn away
CASES = [
    (-540.0, 180.0),
    (-180.0, 180.0),
    (-179.5, -179.5),
    (0.0, 0.0),
    (180.0, 180.0),
    (360.0, 0.0),
    (725.0, 5.0),
]


@pytest.mark.parametrize(("angle", "expected"), CASES)
def test_wrap_deg_of_a_scalar(angle, expected):
    wrapped = wrap_deg(angle)
    assert isinstance(wrapped, float)
    assert wrapped == pytest.approx(expected, abs=1e-12)  # sums of exact binary fractions


def test_wrap_deg_of_an_array_is_the_scalar_wrap_element_wise():
    angles = np.array([angle for angle, _ in CASES])
    np.testing.assert_array_equal(wrap_deg(angles), [wrap_deg(float(a)) for a in angles])
    assert wrap_deg(angles.reshape(7, 1)).shape == (7, 1)


def test_wraps_stay_in_range_and_a_whole_number_of_turns_away(rng):
    angles = rng.uniform(-2000.0, 2000.0, 1000)
    wrapped = wrap_deg(angles)
    assert ((wrapped > -180.0) & (wrapped <= 180.0)).all()
    turns = (angles - wrapped) / 360.0
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)  # |angle| ≤ 2000: error ~1e-13
    radians = wrap_rad(np.radians(angles))
    # an independent reference: the argument of the unit complex number (exact but for rounding)
    np.testing.assert_allclose(radians, np.angle(np.exp(1j * np.radians(angles))), atol=1e-9)
    assert wrap_rad(-math.pi) == pytest.approx(math.pi, abs=1e-15)
