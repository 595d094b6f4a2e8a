"""The moving filter's jump test against simulated trajectories: one wrong measurement is not a
manoeuvre (the velocity stays near the truth), while a jump that lasts and a real turn are followed.

Both motion models (:data:`patriot.tracking.MOTION_MODELS`) share the rule and are run alike."""

from __future__ import annotations

import math

import numpy as np
import pytest

from patriot.records import wrap_deg
from patriot.tracking import FilterConfig, PoseMeasurement
from patriot.tracking.tracker_config import MOTION_MODELS

DT = 0.2  # s, the 5 Hz time step of the scenarios
SIGMA_M, SIGMA_DEG = 0.1, 0.5  # a keypoint pipeline's pose noise on a well-seen aircraft
SPEED = 3.0  # m/s, a taxi


def straight(t: float) -> np.ndarray:
    """Taxiing east at SPEED along y = 0 from x = 100 m, heading 0 (x m, y m, yaw rad)."""
    return np.array([100.0 + SPEED * t, 0.0, 0.0])


def measured(truth: np.ndarray, rng: np.random.Generator) -> PoseMeasurement:
    noise = rng.normal(0.0, [SIGMA_M, SIGMA_M, math.radians(SIGMA_DEG)])
    cov = np.diag([SIGMA_M**2, SIGMA_M**2, math.radians(SIGMA_DEG) ** 2])
    return PoseMeasurement(*(truth + noise), cov)


def run(motion: str, path, rng, offset_at=lambda t: np.zeros(3), steps: int = 40):
    """Filter the measured ``path`` (t → truth) plus ``offset_at(t)`` every DT; the filter after
    each step: [(t, position (2,), velocity (2,))]."""
    track = MOTION_MODELS[motion](measured(path(0.0), rng), FilterConfig())
    out = []
    for step in range(1, steps):
        t = step * DT
        track.predict(DT)
        track.update(measured(path(t) + offset_at(t), rng))
        out.append((t, track.mean[:2].copy(), track.velocity[:2].copy()))
    return out


@pytest.mark.parametrize("motion", sorted(MOTION_MODELS))
@pytest.mark.parametrize("seed", range(5))
def test_one_wrong_measurement_leaves_the_velocity_near_the_truth(motion, seed):
    """At t = 4 s one measurement lies 4.6 m across the path (a keypoint set of the wrong part of
    the aircraft): 46 σ off, far past the jump gate. Read as a manoeuvre it would widen the
    velocity by 4.6 m / 0.2 s = 23 m/s and the track would follow it. As an outlier it pulls the
    pose by centimetres and the velocity stays within 0.5 m/s of the truth at every step (the
    filter's own velocity σ here is about 0.15 m/s; a 23 m/s reading is 40× that)."""
    rng = np.random.default_rng(seed)
    wrong = 20  # the step at t = 4 s

    def offset(t: float) -> np.ndarray:
        return np.array([0.0, 4.6, 0.0]) if round(t / DT) == wrong else np.zeros(3)

    steps = run(motion, straight, rng, offset)
    for t, position, velocity in steps[10:]:
        assert np.linalg.norm(velocity - [SPEED, 0.0]) < 0.5, (t, velocity)
        assert np.linalg.norm(position - straight(t)[:2]) < 0.5, (t, position)


@pytest.mark.parametrize("motion", sorted(MOTION_MODELS))
@pytest.mark.parametrize("seed", range(3))
def test_a_jump_that_lasts_is_followed_from_the_next_step(motion, seed):
    """From t = 4 s every measurement lies 4.6 m across the path (the track had been placed on
    the wrong aircraft part and is now measured right, or the aircraft was moved): the second
    such measurement confirms the jump, and from the third the track is on the new path to
    0.5 m, its velocity back within 1 m/s of the truth by the tenth (2 s)."""
    rng = np.random.default_rng(seed)

    def offset(t: float) -> np.ndarray:
        return np.array([0.0, 4.6, 0.0]) if t >= 4.0 - 1e-9 else np.zeros(3)

    steps = run(motion, straight, rng, offset)
    after = [(t, p, v) for t, p, v in steps if t >= 4.0 - 1e-9]
    for index, (t, position, velocity) in enumerate(after):
        if index >= 2:
            assert np.linalg.norm(position - (straight(t)[:2] + np.array([0.0, 4.6]))) < 0.5, (t, position)
        if index >= 10:
            assert np.linalg.norm(velocity - [SPEED, 0.0]) < 1.0, (t, velocity)


def turn(t: float) -> np.ndarray:
    """Straight at SPEED until 2 s, then a 30°/s left turn (radius 5.7 m), heading along the path."""
    rate = math.radians(30.0)
    if t <= 2.0:
        return straight(t)
    radius, yaw = SPEED / rate, rate * (t - 2.0)
    x0 = straight(2.0)[0]
    return np.array([x0 + radius * math.sin(yaw), radius * (1.0 - math.cos(yaw)), yaw])


@pytest.mark.parametrize("motion", sorted(MOTION_MODELS))
def test_a_sharp_turn_is_still_followed(motion):
    """A 30°/s turn starting between two steps (0.6 m/s² sideways, 6° of heading a step): the
    pose follows it, within 0.5 m and 2° of the truth at every step of the turn (4 σ of the
    measured heading; the bias test widens the rates within a few steps, while a filter that held
    every large innovation as an outlier would fall metres and tens of degrees behind)."""
    rng = np.random.default_rng(7)
    track = MOTION_MODELS[motion](measured(turn(0.0), rng), FilterConfig())
    for step in range(1, 30):
        t = step * DT
        track.predict(DT)
        track.update(measured(turn(t), rng))
        truth = turn(t)
        assert np.linalg.norm(track.mean[:2] - truth[:2]) < 0.5, (t, track.mean, truth)
        assert abs(wrap_deg(math.degrees(track.mean[2] - truth[2]))) < 2.0, (t, track.mean, truth)


@pytest.mark.parametrize("motion", sorted(MOTION_MODELS))
def test_a_measurement_after_a_gap_the_track_coasted_behind_a_turn_is_followed(motion):
    """Unseen for 0.6 s (three steps) while the aircraft turned: the next measurement (σ 0.3 m,
    a far camera's) lies 3.5 m across the coasted path, 5.8 m/s over the gap, past the 5 m/s an
    aircraft changes its velocity by. A change of 5 m/s × 0.6 s = 3 m explains all but 0.5 m of
    it, which the coasted track's uncertainty covers: a manoeuvre, followed at once (the track
    within 1 m of the measurement), not an outlier held for a step."""
    rng = np.random.default_rng(5)
    track = MOTION_MODELS[motion](measured(straight(0.0), rng), FilterConfig())
    for step in range(1, 21):
        track.predict(DT)
        track.update(measured(straight(step * DT), rng))
    for _ in range(3):
        track.predict(DT)
    seen = straight(4.6) + np.array([0.0, 3.5, math.radians(20.0)])
    track.update(PoseMeasurement(*seen, np.diag([0.3**2, 0.3**2, math.radians(2.0) ** 2])))
    assert np.linalg.norm(track.mean[:2] - seen[:2]) < 1.0, track.mean


def parked(t: float) -> np.ndarray:
    """Parked at (100 m, 20 m), heading 30°."""
    return np.array([100.0, 20.0, math.radians(30.0)])


def parked_track(motion: str, rng: np.random.Generator, steps: int = 40):
    """A filter measured still every DT for ``steps`` steps: parked by then (asserted)."""
    track = MOTION_MODELS[motion](measured(parked(0.0), rng), FilterConfig())
    for _ in range(steps):
        track.predict(DT)
        track.update(measured(parked(0.0), rng))
    assert track.stationary
    return track


@pytest.mark.parametrize("motion", sorted(MOTION_MODELS))
@pytest.mark.parametrize(
    "wrong", [np.array([0.0, 3.0, 0.0]), np.array([0.0, 0.0, math.radians(12.0)])], ids=["3 m", "12 deg"]
)
def test_one_wrong_fit_of_a_parked_aircraft_leaves_it_parked_where_it_is(motion, wrong):
    """One pose 3 m off (30 σ of the measurement) or 12° off (24 σ): held, the track stays parked
    and within 0.1 m and 0.3° of the truth (a parked track's running mean is a few centimetres
    and a tenth of a degree good after 8 s of 0.1 m / 0.5° measurements), also after the step."""
    rng = np.random.default_rng(3)
    track = parked_track(motion, rng)
    for offset in (wrong, np.zeros(3), np.zeros(3)):
        track.predict(DT)
        track.update(measured(parked(0.0) + offset, rng))
        assert track.stationary
        assert np.linalg.norm(track.mean[:2] - parked(0.0)[:2]) < 0.1, track.mean
        assert abs(wrap_deg(math.degrees(track.mean[2] - parked(0.0)[2]))) < 0.3, track.mean


@pytest.mark.parametrize("motion", sorted(MOTION_MODELS))
def test_a_parked_aircraft_moved_for_good_is_followed_from_the_second_step(motion):
    """Measured 3 m off from one step on (it was towed while unseen, or the track had been placed
    wrong): the second such pose ends the parked mode and from the third the track is within
    0.5 m of the new place."""
    rng = np.random.default_rng(4)
    track = parked_track(motion, rng)
    moved = parked(0.0) + np.array([0.0, 3.0, 0.0])
    for step in range(6):
        track.predict(DT)
        track.update(measured(moved, rng))
        if step >= 2:
            assert np.linalg.norm(track.mean[:2] - moved[:2]) < 0.5, (step, track.mean)
    assert not track.stationary
