"""The tracker names a vehicle's front: by its direction of travel, else by the named fronts' evidence
summed over steps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from patriot.errors import PatriotError
from patriot.records import DeckPose
from patriot.tracking.filters import FilterConfig
from patriot.tracking.measurements import PoseMeasurement
from patriot.tracking.tracker import MOTION_MODELS, DeckTracker, TrackerConfig
from patriot.tracking.vehicle_front import FrontConfig, nearer_branch


def axis_detection(x: float, y: float, heading_deg: float) -> DeckPose:
    """A tractor detection whose yaw is only the axis of ``heading_deg`` (in (−90°, 90°])."""
    axis = math.remainder(heading_deg, 180.0)
    covariance = np.diag([0.05**2, 0.05**2, math.radians(1.0) ** 2])
    return DeckPose("d", "tractor", x, y, axis, 0.9, covariance, yaw_axis=True)


def run(path, steps: int = 20, dt: float = 0.2) -> list[DeckPose | None]:
    """Feed ``path(t) -> (x, y, heading)`` to a tracker; the tractor's track at each step."""
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True))
    out = []
    for i in range(steps):
        t = i * dt
        tracked = tracker.update(t, [axis_detection(*path(t))])
        out.append(tracked[0] if tracked else None)
    return out


def heading_error(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def test_the_branch_nearer_the_reference():
    assert math.degrees(nearer_branch(math.radians(-30.0), math.radians(140.0))) == pytest.approx(150.0)
    assert math.degrees(nearer_branch(math.radians(-30.0), math.radians(-10.0))) == pytest.approx(-30.0)


@pytest.mark.parametrize("heading_deg", [150.0, -100.0, 20.0])
def test_a_moving_vehicles_front_is_where_it_drives(heading_deg):
    r = math.radians(heading_deg)
    tracks = run(lambda t: (230.0 + 2.0 * t * math.cos(r), -5.0 + 2.0 * t * math.sin(r), heading_deg))
    assert tracks[0].yaw_deg is None  # not moving yet: the end is unknown
    last = tracks[-1]
    assert last.yaw_deg is not None and heading_error(last.yaw_deg, heading_deg) < 2.0


def test_a_vehicle_that_backs_up_later_keeps_its_front():
    def path(t: float) -> tuple[float, float, float]:
        s = 2.0 * t if t <= 2.0 else 4.0 - 1.5 * (t - 2.0)  # forward 2 s, then backing up
        return 230.0 + s, 0.0, 0.0

    tracks = run(path, steps=30)
    assert all(heading_error(p.yaw_deg, 0.0) < 2.0 for p in tracks[-10:])


def test_a_parked_vehicle_has_no_heading():
    tracks = run(lambda t: (230.0, 0.0, 60.0))
    assert all(p.yaw_deg is None for p in tracks)


COVARIANCE = np.diag([0.05**2, 0.05**2, math.radians(1.0) ** 2])


def named_detection(x: float, y: float, heading_deg: float, evidence: float | None = None) -> DeckPose:
    """A tractor detection whose outline fit named its front: ``heading_deg`` is a full heading,
    ``evidence`` its ``front_evidence`` (None: not measured)."""
    return DeckPose("d", "tractor", x, y, heading_deg, 0.9, COVARIANCE, front_evidence=evidence)


def run_named(
    path,
    named_heading,
    steps: int = 20,
    dt: float = 0.2,
    config: TrackerConfig | None = None,
    evidence=lambda t: None,
):
    """Feed ``path(t) -> (x, y)`` with the named heading ``named_heading(t)`` and its evidence
    ``evidence(t)`` to a tracker."""
    tracker = DeckTracker(config or TrackerConfig(confirm_at_start=True))
    out = []
    for i in range(steps):
        t = i * dt
        tracked = tracker.update(t, [named_detection(*path(t), named_heading(t), evidence(t))])
        assert len(tracked) == 1 and tracked[0].id == "T001", (i, [p.id for p in tracked])
        out.append(tracked[0])
    return out


def test_a_parked_vehicles_named_front_is_taken_once_its_evidence_leads_and_kept_through_a_step_naming_the_other_end():
    # each step names the front 30° with evidence 0.04 but step 8, which names the other end: with
    # named_evidence 0.1 the front is taken at the third step (0.12) and step 8 leaves it 0.28 ahead
    config = TrackerConfig(confirm_at_start=True, front=FrontConfig(named_evidence=0.1))
    tracks = run_named(
        lambda t: (230.0, -5.0),
        lambda t: 210.0 if round(t / 0.2) == 8 else 30.0,
        config=config,
        evidence=lambda t: 0.04,
    )
    assert all(p.yaw_deg is None for p in tracks[:2])  # not enough evidence yet: not sure
    assert all(p.yaw_deg is not None and heading_error(p.yaw_deg, 30.0) < 1.0 for p in tracks[2:])


def test_a_front_named_as_strongly_one_way_as_the_other_is_not_taken():
    config = TrackerConfig(confirm_at_start=True, front=FrontConfig(named_evidence=0.1))
    tracks = run_named(
        lambda t: (230.0, -5.0),
        lambda t: 30.0 if round(t / 0.2) % 2 else 210.0,
        config=config,
        evidence=lambda t: 0.06,
    )
    assert all(p.yaw_deg is None for p in tracks)


def test_one_strongly_named_step_outweighs_weakly_named_steps_the_other_way():
    # the first three steps name 210° weakly (0.04 each: taken at the third), then 30° strongly
    config = TrackerConfig(confirm_at_start=True, front=FrontConfig(named_evidence=0.1))
    tracks = run_named(
        lambda t: (230.0, -5.0),
        lambda t: 210.0 if round(t / 0.2) < 3 else 30.0,
        config=config,
        evidence=lambda t: 0.04 if round(t / 0.2) < 3 else 0.3,
    )
    assert heading_error(tracks[2].yaw_deg, 210.0) < 1.0
    assert all(heading_error(p.yaw_deg, 30.0) < 1.0 for p in tracks[3:])


@pytest.mark.parametrize("named_evidence", [0.05, 0.15])
def test_a_run_of_wrongly_named_first_steps_is_undone_by_the_steps_that_follow(named_evidence):
    # parked; the outline names 210° on the first three steps, then 30° (the right end), each
    # step's evidence unmeasured (it counts named_evidence)
    config = TrackerConfig(confirm_at_start=True, front=FrontConfig(named_evidence=named_evidence))
    tracks = run_named(
        lambda t: (230.0, -5.0), lambda t: 210.0 if round(t / 0.2) < 3 else 30.0, steps=25, config=config
    )
    assert heading_error(tracks[0].yaw_deg, 210.0) < 1.0  # taken at once, then turned round
    assert all(heading_error(p.yaw_deg, 30.0) < 1.0 for p in tracks[-5:])


@pytest.mark.parametrize("min_travel_m", [1.0, 0.0])
def test_a_parked_vehicle_whose_position_jitters_along_its_body_keeps_its_named_front(min_travel_m):
    # parked facing 60°; every other step the measurement slides 0.4 m back along the body (a fit
    # of the reversed mesh): the filter reads that as well over 1 m/s, but the track never lies
    # 1 m from its first measurement, so its travel names no front; with no such bound it does
    r = math.radians(60.0)

    def path(t: float) -> tuple[float, float]:
        back = 0.4 * (round(t / 0.2) % 2)
        return 230.0 - back * math.cos(r), -5.0 - back * math.sin(r)

    config = TrackerConfig(confirm_at_start=True, front=FrontConfig(min_travel_m=min_travel_m))
    tracks = run_named(path, lambda t: 60.0, config=config, evidence=lambda t: 0.2)
    wrong = [p for p in tracks if p.yaw_deg is not None and heading_error(p.yaw_deg, 60.0) > 90.0]
    assert (not wrong) if min_travel_m == 1.0 else wrong


@pytest.mark.parametrize("named_evidence", [0.05, 0.5])
def test_a_moving_vehicles_travel_overrules_a_front_named_the_other_way(named_evidence):
    # driving along 40° from the start, the outline naming 220° (the reversed end) on every step
    r = math.radians(40.0)
    config = TrackerConfig(confirm_at_start=True, front=FrontConfig(named_evidence=named_evidence))
    tracks = run_named(
        lambda t: (230.0 + 2.0 * t * math.cos(r), 2.0 * t * math.sin(r)), lambda t: 220.0, config=config
    )
    assert all(heading_error(p.yaw_deg, 40.0) < 3.0 for p in tracks[-8:])


def test_a_vehicle_that_stood_then_drives_off_turns_to_its_travel():
    # parked 2 s with the outline naming 190° (sustained, so taken), then driving along 10°
    def path(t: float) -> tuple[float, float]:
        return 230.0 + 2.0 * max(0.0, t - 2.0) * math.cos(math.radians(10.0)), 2.0 * max(
            0.0, t - 2.0
        ) * math.sin(math.radians(10.0))

    tracks = run_named(path, lambda t: 190.0, steps=30)
    assert heading_error(tracks[9].yaw_deg, 190.0) < 2.0  # the named front while it stood
    assert all(heading_error(p.yaw_deg, 10.0) < 3.0 for p in tracks[-8:])


def test_a_vehicle_that_backs_up_after_driving_keeps_its_front_against_a_named_reverse():
    # forward 2 s along 0°, then backing up; from then on the outline names the wrong end
    def path(t: float) -> tuple[float, float]:
        return 230.0 + (2.0 * t if t <= 2.0 else 4.0 - 1.5 * (t - 2.0)), 0.0

    tracks = run_named(path, lambda t: 0.0 if t <= 2.0 else 180.0, steps=30)
    assert all(heading_error(p.yaw_deg, 0.0) < 2.0 for p in tracks[-15:])


def position_detection(x: float, y: float, rng: np.random.Generator, sigma_m: float) -> DeckPose:
    """A tractor detection of position only (one camera's box tells no axis), its position
    off by Gaussian noise of σ ``sigma_m``."""
    x, y = x + rng.normal(0.0, sigma_m), y + rng.normal(0.0, sigma_m)
    covariance = np.diag([sigma_m**2, sigma_m**2, math.inf])
    return DeckPose("d", "tractor", float(x), float(y), None, 0.9, covariance)


def run_positions(path, steps: int = 25, dt: float = 0.2, sigma_m: float = 0.05, seed: int = 0):
    """Feed ``path(t) -> (x, y)`` as position-only detections; the tractor's track each step.
    σ 5 cm: about the step-to-step scatter of a fused vehicle position on the validation renders."""
    rng = np.random.default_rng(seed)
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True))
    return [
        tracker.update(i * dt, [position_detection(*path(i * dt), rng, sigma_m)])[0] for i in range(steps)
    ]


@pytest.mark.parametrize("heading_deg", [-135.0, 30.0, 95.0])
def test_a_vehicle_seen_without_an_axis_is_headed_along_its_travel(heading_deg):
    # 2.5 m/s along a straight line: the heading is the travel's, within the 5° of the vehicles'
    # spec once it has driven a couple of metres (white position noise of 5 cm over 0.5 m steps)
    r = math.radians(heading_deg)
    tracks = run_positions(lambda t: (230.0 + 2.5 * t * math.cos(r), 5.0 + 2.5 * t * math.sin(r)))
    assert tracks[0].yaw_deg is None  # one position tells no direction
    assert all(p.yaw_deg is not None and heading_error(p.yaw_deg, heading_deg) < 5.0 for p in tracks[-15:])


def test_a_vehicle_seen_without_an_axis_follows_its_turn():
    # a quarter circle of 15 m radius at 2.5 m/s: its heading is the path's tangent
    radius, speed = 15.0, 2.5

    def path(t: float) -> tuple[float, float]:
        a = speed * t / radius
        return 230.0 + radius * math.sin(a), radius * (1.0 - math.cos(a))

    tracks = run_positions(path, steps=30)
    for i, track in enumerate(tracks[-15:], start=15):
        tangent = math.degrees(speed * i * 0.2 / radius)
        assert track.yaw_deg is not None and heading_error(track.yaw_deg, tangent) < 5.0


def test_a_vehicle_seen_without_an_axis_keeps_its_front_while_it_backs_up():
    def path(t: float) -> tuple[float, float]:
        return 230.0 + (2.5 * t if t <= 3.0 else 7.5 - 1.5 * (t - 3.0)), 0.0

    tracks = run_positions(path, steps=35)
    assert all(heading_error(p.yaw_deg, 0.0) < 5.0 for p in tracks[-12:])


def test_a_parked_vehicle_seen_without_an_axis_has_no_heading():
    tracks = run_positions(lambda t: (230.0, 0.0), steps=25, sigma_m=0.3)
    assert all(p.yaw_deg is None for p in tracks)


def test_the_front_rule_checks_its_thresholds():
    with pytest.raises(PatriotError, match="named_evidence"):
        FrontConfig(named_evidence=0.0)
    with pytest.raises(PatriotError, match="min_travel_m"):
        FrontConfig(min_travel_m=-1.0)
    with pytest.raises(PatriotError, match="min_speed_mps"):
        FrontConfig(min_speed_mps=0.0)
    with pytest.raises(PatriotError, match="travel_sigma_deg"):
        FrontConfig(travel_sigma_deg=0.0)


@pytest.mark.parametrize("model", ["constant_velocity", "kinematic"])
def test_turning_a_filter_round_keeps_its_motion(model):
    # a track moving along 30° at 2 m/s: turned round, the heading is 210° and the velocity the same
    r = math.radians(30.0)
    first = PoseMeasurement(0.0, 0.0, r, np.diag([0.01, 0.01, 1e-4]))
    track = MOTION_MODELS[model](first, FilterConfig())
    for k in range(1, 11):
        track.predict(0.2)
        track.update(
            PoseMeasurement(0.4 * k * math.cos(r), 0.4 * k * math.sin(r), r, np.diag([0.01, 0.01, 1e-4]))
        )
    before = track.velocity.copy()
    track.turn_round()
    assert heading_error(math.degrees(track.mean[2]), 210.0) < 1.0
    # the same numbers: only the state's sign and the heading's branch change
    np.testing.assert_allclose(track.velocity, before, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(track.covariance) > 0.0)
