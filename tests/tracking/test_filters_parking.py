"""The parked mode is one implementation for both aircraft motion models: on the same measurements
(an aircraft standing, taxiing straight along its heading, standing again) the constant-velocity
and the kinematic filter park, unpark and park again at the same measurements, at the times the
configuration says, with their rates zeroed when they park."""

from __future__ import annotations

import math

import numpy as np
import pytest

from patriot.tracking.filters import ConstantVelocityPoseFilter, FilterConfig
from patriot.tracking.kinematic import KinematicPoseFilter
from patriot.tracking.measurements import PoseMeasurement

DT_S = 0.25  # a binary fraction: the parked wait adds up to stationary_after_s exactly
START_MOVING, STOP_MOVING, STEPS = 12, 24, 60  # measurement indices
SPEED_MPS = 1.5


def stand_taxi_stand(seed: int | None) -> list[PoseMeasurement]:
    """Poses every DT_S s: standing, taxiing at SPEED_MPS along the heading, standing again; with
    σ 0.1 m / 0.5° noise (seed None: exact)."""
    rng = np.random.default_rng(seed)
    sigma = np.array([0.1, 0.1, math.radians(0.5)])
    covariance = np.diag(sigma**2)
    x, y, yaw = 50.0, -10.0, math.radians(30.0)
    measurements = []
    for k in range(STEPS):
        speed = SPEED_MPS if START_MOVING <= k < STOP_MOVING else 0.0
        x, y = x + speed * DT_S * math.cos(yaw), y + speed * DT_S * math.sin(yaw)
        noise = np.zeros(3) if seed is None else rng.normal(0.0, sigma)
        measurements.append(PoseMeasurement(x + noise[0], y + noise[1], yaw + noise[2], covariance))
    return measurements


def parked_flags(filter_class, measurements, config):
    """The filter's ``stationary`` after each measurement but the first (which starts it), and its
    velocity at each step it parked."""
    filt = filter_class(measurements[0], config)
    flags, velocities_when_parked = [], []
    for measurement in measurements[1:]:
        was_parked = filt.stationary
        filt.predict(DT_S)
        filt.update(measurement)
        flags.append(filt.stationary)
        if filt.stationary and not was_parked:
            velocities_when_parked.append(filt.velocity)
    return flags, velocities_when_parked


@pytest.mark.parametrize("seed", [None, 0, 1, 2])
def test_both_motion_models_park_and_unpark_at_the_same_measurements(seed):
    config = FilterConfig()
    measurements = stand_taxi_stand(seed)
    constant_velocity, cv_velocities = parked_flags(ConstantVelocityPoseFilter, measurements, config)
    kinematic, kinematic_velocities = parked_flags(KinematicPoseFilter, measurements, config)
    assert constant_velocity == kinematic

    # parked once stationary_after_s has passed with at least stationary_after_updates still updates
    wait = max(math.ceil(config.stationary_after_s / DT_S), config.stationary_after_updates)
    assert kinematic.index(True) == wait - 1 and not any(kinematic[: wait - 1])
    # the taxiing starts with measurement START_MOVING (flag index START_MOVING - 1): unparked
    # within two measurements, and moving all the while it taxis
    unparked = kinematic.index(False, wait)
    assert START_MOVING - 1 <= unparked <= START_MOVING + 1
    assert not any(kinematic[unparked : STOP_MOVING - 1])
    # standing again: parked again and kept parked to the end
    parked_again = kinematic.index(True, unparked)
    assert parked_again >= STOP_MOVING - 1 + wait - 1
    assert all(kinematic[parked_again:])
    # each time it parks, every rate is zero in both models
    assert len(cv_velocities) == len(kinematic_velocities) == 2
    for velocity in cv_velocities + kinematic_velocities:
        np.testing.assert_array_equal(velocity, np.zeros(3))


def test_a_longer_wait_parks_both_models_later_alike():
    config = FilterConfig(stationary_after_s=2.0)
    measurements = stand_taxi_stand(0)
    constant_velocity, _ = parked_flags(ConstantVelocityPoseFilter, measurements, config)
    kinematic, _ = parked_flags(KinematicPoseFilter, measurements, config)
    assert constant_velocity == kinematic
    assert kinematic.index(True) == math.ceil(2.0 / DT_S) - 1
