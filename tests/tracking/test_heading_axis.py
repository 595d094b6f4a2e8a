"""The tracker turns a vehicle's heading axis (yaw modulo 180°) into a heading by its motion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from patriot.records import DeckPose
from patriot.tracking.heading_axis import nearer_branch
from patriot.tracking.tracker import DeckTracker, TrackerConfig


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


def test_a_parked_vehicles_named_front_is_kept_through_a_step_that_names_the_other_end():
    # an outline fit names the front (a full heading, yaw_axis False); at step 8 it names the
    # other end: the track neither turns round nor splits in two
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True))
    covariance = np.diag([0.05**2, 0.05**2, math.radians(1.0) ** 2])
    headings = []
    for i in range(15):
        heading = 210.0 if i == 8 else 30.0
        detection = DeckPose("d", "tractor", 230.0, -5.0, heading, 0.9, covariance)
        tracked = tracker.update(0.2 * i, [detection])
        assert len(tracked) == 1 and tracked[0].id == "T001", (i, [t.id for t in tracked])
        headings.append(tracked[0].yaw_deg)
    assert all(h is not None and heading_error(h, 30.0) < 1.0 for h in headings)
