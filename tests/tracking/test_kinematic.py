"""The kinematic (unicycle) aircraft filter: the arc step against circle geometry and its Jacobian
against finite differences; a coasting turn keeps the heading on the path where the
constant-velocity filter does not; the heading follows the measured path when no heading is
measured; push-back (tail first) keeps its heading; a parked aircraft neither jitters nor drifts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from patriot.records import DeckPose, wrap_deg
from patriot.tracking import DeckTracker, TrackerConfig
from patriot.tracking.filters import ConstantVelocityPoseFilter
from patriot.tracking.kinematic import KinematicPoseFilter, UnicycleStep, unicycle_step
from patriot.tracking.measurements import PoseMeasurement

FILTERS = {"constant_velocity": ConstantVelocityPoseFilter, "kinematic": KinematicPoseFilter}


def on_circle(t: float, speed: float, rate_dps: float, start=(150.0, 0.0, 90.0)) -> np.ndarray:
    """(x m, y m, yaw rad) at ``t`` s on a circle driven at ``speed`` m/s (negative: tail first),
    turning at ``rate_dps``, from ``start`` (x, y, yaw°): the centre lies a radius to the side."""
    x0, y0, yaw0 = start[0], start[1], math.radians(start[2])
    rate = math.radians(rate_dps)
    yaw = yaw0 + rate * t
    if abs(rate) < 1e-12:
        return np.array([x0 + speed * t * math.cos(yaw0), y0 + speed * t * math.sin(yaw0), yaw0])
    radius = speed / rate
    cx, cy = x0 - radius * math.sin(yaw0), y0 + radius * math.cos(yaw0)
    return np.array([cx + radius * math.sin(yaw), cy - radius * math.cos(yaw), yaw])


def measure(rng, truth, sigma_m: float, sigma_deg: float, with_yaw: bool = True) -> PoseMeasurement:
    noisy = truth + rng.normal(0.0, [sigma_m, sigma_m, math.radians(sigma_deg)])
    covariance = np.diag([sigma_m**2, sigma_m**2, math.radians(sigma_deg) ** 2])
    return PoseMeasurement(noisy[0], noisy[1], float(noisy[2]) if with_yaw else None, covariance)


def heading_error_deg(filtered_yaw: float, true_yaw: float) -> float:
    return abs(wrap_deg(math.degrees(filtered_yaw - true_yaw)))


def test_the_step_follows_the_circle_and_its_jacobian_matches_finite_differences():
    state = np.array([150.0, 0.0, math.radians(90.0), 4.0, math.radians(12.0)])
    for dt in (0.1, 2.0):
        new, _ = unicycle_step(state, UnicycleStep(dt, dt))
        # the independent reference: the point on the circle of radius speed / rate
        np.testing.assert_allclose(new[:3], on_circle(dt, 4.0, 12.0), atol=1e-9)
    straight, _ = unicycle_step(state * [1, 1, 1, 1, 0], UnicycleStep(2.0, 2.0))
    np.testing.assert_allclose(straight[:2], [150.0, 8.0], atol=1e-9)
    # decaying rates, a rate near zero (the series branch) and a sharp one
    for rate_dps in (12.0, 1e-5, -35.0):
        point = np.array([3.0, -2.0, 0.7, -2.5, math.radians(rate_dps)])
        step = UnicycleStep(travel_s=0.4, turn_s=0.3, speed_factor=0.9, yaw_rate_factor=0.8)
        _, jacobian = unicycle_step(point, step)
        numeric = np.zeros((5, 5))
        for axis in range(5):
            delta = np.zeros(5)
            delta[axis] = 1e-6
            ahead, behind = unicycle_step(point + delta, step)[0], unicycle_step(point - delta, step)[0]
            numeric[:, axis] = (ahead - behind) / 2e-6
        # central differences: truncation O(h²) ≈ 1e-12, rounding ≈ 1e-16 / h ≈ 1e-10
        np.testing.assert_allclose(jacobian, numeric, atol=1e-7)


def coast_through_a_turn(filter_class, rng) -> tuple[float, float]:
    """4 s measured (10 Hz, σ 5 cm, 0.3°) in a 4 m/s, 12°/s taxiing turn, then 2 s unmeasured.
    Returns (heading off the predicted path's direction °, position error to the truth m)."""
    first = measure(rng, on_circle(0.0, 4.0, 12.0), 0.05, 0.3)
    filt = filter_class(first)
    for k in range(1, 41):
        filt.predict(0.1)
        filt.update(measure(rng, on_circle(0.1 * k, 4.0, 12.0), 0.05, 0.3))
    before = filt.mean[:2].copy()
    for _ in range(20):
        before = filt.mean[:2].copy()
        filt.predict(0.1)
    path = filt.mean[:2] - before  # the last coasting step: the direction the track moves in
    off_path = heading_error_deg(filt.mean[2], math.atan2(path[1], path[0]))
    position_error = float(np.linalg.norm(filt.mean[:2] - on_circle(6.0, 4.0, 12.0)[:2]))
    return off_path, position_error


def test_a_coasting_turn_keeps_the_heading_on_the_path(rng):
    kinematic_off, kinematic_error = coast_through_a_turn(KinematicPoseFilter, rng)
    constant_off, constant_error = coast_through_a_turn(ConstantVelocityPoseFilter, rng)
    # the heading turns on (decaying rate: ≈ 10° in 2 s) while the constant velocity goes straight
    assert constant_off > 8.0
    # the unicycle moves along its heading: off the path only by the arc of one 0.1 s step
    assert kinematic_off < 0.5
    # and the arc of the decayed turn ends nearer the truth than the straight line
    assert kinematic_error < 0.6 * constant_error


def turn_then_straight(t: float) -> np.ndarray:
    """A 12°/s turn at 3 m/s for 4 s, then straight on at 3 m/s."""
    if t <= 4.0:
        return on_circle(t, 3.0, 12.0)
    corner = on_circle(4.0, 3.0, 12.0)
    return on_circle(t - 4.0, 3.0, 0.0, (corner[0], corner[1], math.degrees(corner[2])))


@pytest.mark.parametrize("motion", sorted(FILTERS))
def test_the_heading_follows_a_path_measured_without_headings(rng, motion):
    """Poses while turning, then 4 s of positions alone (the heading unmeasured) as the turn ends."""
    filt = FILTERS[motion](measure(rng, turn_then_straight(0.0), 0.05, 0.3))
    errors = []
    for k in range(1, 81):
        t = 0.1 * k
        filt.predict(0.1)
        filt.update(measure(rng, turn_then_straight(t), 0.05, 0.3, with_yaw=t <= 4.0))
        if t > 4.0:
            errors.append(heading_error_deg(filt.mean[2], turn_then_straight(t)[2]))
    if motion == "kinematic":
        # the path's bend shows once the heading is ~10° off (σ 5 cm against 0.3 m a step), then
        # the heading is pulled back onto the straight path, to within the degree or two that
        # positions this noisy give a heading
        assert max(errors) < 20.0
        assert np.median(errors[-10:]) < 1.5 and max(errors[-10:]) < 3.0
    else:  # nothing ties the heading to the path: the turn rate runs it away (≈ 48° in 4 s)
        assert errors[-1] > 30.0


def test_push_back_keeps_the_heading_and_moves_tail_first(rng):
    """Parked 3 s, then pushed tail first at 1 m/s while the tractor swings it at 5°/s; the last
    second measured by positions alone."""
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True, aircraft_motion="kinematic"))
    start = (120.0, -20.0, 90.0)

    def truth(t: float) -> np.ndarray:
        return on_circle(max(t - 3.0, 0.0), -1.0, 5.0, start)

    errors = []
    for k in range(90):
        t = 0.1 * k
        pose = truth(t) + rng.normal(0.0, [0.1, 0.1, math.radians(0.5)])
        yaw = math.degrees(pose[2]) if t < 8.0 else None
        covariance = np.diag([0.01, 0.01, math.radians(0.5) ** 2])
        (track,) = tracker.update(t, [DeckPose("det", "fa18", pose[0], pose[1], yaw, 0.9, covariance)])
        if k == 29:
            assert tracker.tracks[0].stationary
        errors.append(abs(wrap_deg(track.yaw_deg - math.degrees(truth(t)[2]))))
    filt = tracker._entries[0].filter
    assert isinstance(filt, KinematicPoseFilter)
    assert not filt.stationary
    assert max(errors) < 3.0  # never flipped (a flip is 180° off)
    assert filt.speed == pytest.approx(-1.0, abs=0.2)  # moving tail first
    heading = np.array([math.cos(filt.mean[2]), math.sin(filt.mean[2])])
    assert float(filt.velocity[:2] @ heading) < -0.8


def test_a_parked_aircraft_neither_jitters_nor_drifts(rng):
    truth = np.array([210.0, -14.0, math.radians(135.0)])
    config = TrackerConfig(
        max_coast_s=2.0, max_coast_stationary_s=60.0, confirm_at_start=True, aircraft_motion="kinematic"
    )
    tracker = DeckTracker(config)
    raw, filtered = [], []
    for k in range(200):
        t = 0.1 * k
        noisy = truth + rng.normal(0.0, [0.3, 0.3, math.radians(1.0)])
        covariance = np.diag([0.09, 0.09, math.radians(1.0) ** 2])
        detection = DeckPose("det", "fa18", noisy[0], noisy[1], math.degrees(noisy[2]), 0.9, covariance)
        (track,) = tracker.update(t, [detection])
        if t >= 4.0:  # settled
            raw.append([detection.x, detection.y, detection.yaw_deg])
            filtered.append([track.x, track.y, track.yaw_deg])
    assert isinstance(tracker._entries[0].filter, KinematicPoseFilter)
    assert tracker.tracks[0].stationary
    raw, filtered = np.array(raw), np.array(filtered)
    np.testing.assert_array_less(filtered.std(axis=0), 0.2 * raw.std(axis=0))  # >= 5x less jitter
    assert np.abs(filtered[:, :2] - truth[:2]).max() < 0.3  # never farther off than one raw sigma
    assert np.abs(filtered[:, 2] - math.degrees(truth[2])).max() < 1.0
    last = filtered[-1]
    for t in np.arange(20.0, 30.05, 0.1):  # 10 s hidden
        (coasting,) = tracker.update(t, [])
        assert coasting.predicted is True
        assert math.hypot(coasting.x - last[0], coasting.y - last[1]) < 0.02
        assert abs(wrap_deg(coasting.yaw_deg - last[2])) < 0.05


def test_people_and_headingless_aircraft_keep_the_constant_velocity_filter():
    tracker = DeckTracker(TrackerConfig(aircraft_motion="kinematic"))
    covariance = np.eye(3) * 0.01
    tracker.update(
        0.0,
        [
            DeckPose("a", "fa18", 100.0, 0.0, 90.0, 0.9, covariance),
            DeckPose("b", "fa18", 150.0, 0.0, None, 0.9, covariance),
            DeckPose("c", "person", 130.0, 10.0, 45.0, 0.9, covariance),
        ],
    )
    kinds = [type(entry.filter) for entry in tracker._entries]
    assert kinds == [KinematicPoseFilter, ConstantVelocityPoseFilter, ConstantVelocityPoseFilter]
    assert not tracker._entries[2].filter.has_yaw  # a person: position only


@pytest.mark.parametrize("heading_deg, speed", [(30.0, 2.0), (-120.0, -1.5)])
def test_a_constant_velocity_track_continues_on_the_unicycle_with_its_pose_and_motion(heading_deg, speed):
    # a track driving (or backing, speed < 0) along its heading: the unicycle filter taking it
    # over has the same pose, the same velocity and predicts the same next position
    r = math.radians(heading_deg)
    velocity = speed * np.array([math.cos(r), math.sin(r)])
    cov = np.diag([0.01, 0.01, 1e-4])
    track = ConstantVelocityPoseFilter(PoseMeasurement(0.0, 0.0, r, cov))
    for k in range(1, 11):
        track.predict(0.2)
        x, y = velocity * 0.2 * k
        track.update(PoseMeasurement(float(x), float(y), r, cov))
    unicycle = KinematicPoseFilter.continued_from(track)
    np.testing.assert_allclose(unicycle.mean, track.mean, atol=1e-12)
    np.testing.assert_allclose(unicycle.covariance, track.covariance, atol=1e-12)
    np.testing.assert_allclose(unicycle.velocity[:2], track.velocity[:2], atol=1e-9)
    assert unicycle.speed == pytest.approx(speed, abs=0.05)  # the signed speed along the heading
    track.predict(0.5)
    unicycle.predict(0.5)
    np.testing.assert_allclose(unicycle.mean[:2], track.mean[:2], atol=1e-3)
