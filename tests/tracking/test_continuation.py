"""Slow step rates: a tentative track's gate covers the fastest taxi, and a track confirmed where a
moving, coasting track could have gone continues that track (``patriot.tracking.continuation``)."""

from __future__ import annotations

import math

import numpy as np

from patriot.tracking import DeckTracker, TrackerConfig
from patriot.tracking.continuation import reachable
from patriot.tracking.track_entry import TrackEntry

# An aircraft taxiing east at 3 m/s that, just after a time step, turns 60° and speeds up to
# 8.5 m/s (the built-in scenario's fastest taxi; keyframes are joined by straight lines, so the
# change is instant). Time steps every 1.2 s (a live loop processing every sixth frame of a 5 fps
# clip): the first step after the change is 8 m off the track's prediction, more than the
# 5 m/s × 1.2 s an aircraft changes its motion by (held as an outlier), the next 17 m (beyond
# the 12 m association gate), and each later sighting is 10.2 m from the last.
CHANGE_T, STEP_S, FAST_MPS = 9.7, 1.2, 8.5
_after = (3.0 * CHANGE_T, 0.0)
_heading = math.radians(60.0)
FAST_TAXI = [
    (0.0, 0.0, 0.0, 0.0),
    (CHANGE_T, *_after, 0.0),
    (20.0, _after[0] + FAST_MPS * 10.3 * math.cos(_heading), FAST_MPS * 10.3 * math.sin(_heading), 60.0),
]


def run(config: TrackerConfig, trajectory, measure):
    """Track the fast taxi every ``STEP_S``, measured to 2 cm and 0.15° (an outline-refined
    pose's σ); per step the time, the truth and the reported confirmed aircraft tracks."""
    path = trajectory(FAST_TAXI)
    tracker = DeckTracker(config)
    reported = []
    for t in np.arange(0.0, 20.0, STEP_S):
        poses = tracker.update(float(t), [measure(path(t), sigma_m=0.02, sigma_deg=0.15)])
        reported.append((float(t), path(t), [p for p in poses if p.state == "confirmed"]))
    return reported


def test_a_fast_taxi_that_changes_its_motion_between_slow_steps_keeps_its_track(trajectory, measure):
    reported = run(TrackerConfig(confirm_at_start=True), trajectory, measure)
    first_id = reported[0][2][0].id
    # lost at the two steps after the change; its third sighting since confirms a track, which
    # continues the lost one: one aircraft under its first id, no ghost
    for t, (x, y, _), confirmed in reported:
        if t >= CHANGE_T + 4 * STEP_S:
            assert [p.id for p in confirmed] == [first_id], t
            (track,) = confirmed
            assert math.hypot(track.x - x, track.y - y) < 1.0, t


def test_without_the_rules_the_same_taxi_is_lost(trajectory, measure):
    """The same steps with a tentative gate that grows at the established tracks' 5 m/s and no
    continuation: each sighting after the change starts a new tentative track 10 m from the last,
    none is confirmed, and the deck loses the aircraft (what the two rules are for)."""
    config = TrackerConfig(confirm_at_start=True, tentative_speed_mps=5.0, continue_lost=False)
    late = [row for row in run(config, trajectory, measure) if row[0] >= CHANGE_T + 4 * STEP_S]
    assert late
    for _, (x, y, _), confirmed in late:
        assert all(math.hypot(p.x - x, p.y - y) > 1.0 for p in confirmed)


def test_a_parked_aircraft_hidden_behind_another_is_not_taken_for_a_newcomer(trajectory, measure):
    """A parked aircraft whose detections stop (hidden) keeps its own coasting track when another
    aircraft appears 15 m away and is confirmed: a parked aircraft does not drive off unseen."""
    parked = trajectory([(0, 100.0, 0.0, 90), (30, 100.0, 0.0, 90)])
    newcomer = trajectory([(0, 115.0, 0.0, 0), (30, 145.0, 0.0, 0)])
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True))
    for t in np.arange(0.0, 8.0, 0.2):
        detections = [measure(parked(t), detection_id="a")] if t < 5.0 else []
        if t >= 5.0:
            detections.append(measure(newcomer(t), detection_id="b"))
        poses = tracker.update(float(t), detections)
    ids = {p.id: p for p in poses if p.state != "tentative"}
    assert len(ids) == 2
    parked_track = min(ids.values(), key=lambda p: math.hypot(p.x - 100.0, p.y))
    assert parked_track.state == "coasting"
    assert math.hypot(parked_track.x - 100.0, parked_track.y) < 0.5


def test_reachable_is_gate_plus_speed_times_the_time_unseen():
    entry = TrackEntry.__new__(TrackEntry)
    entry.last_seen_t, entry.last_seen_xy = 10.0, (0.0, 0.0)
    # 3 m + 10 m/s × 2 s = 23 m
    assert reachable(entry, (22.9, 0.0), 12.0, 3.0, 10.0)
    assert not reachable(entry, (0.0, 23.1), 12.0, 3.0, 10.0)
    entry.last_seen_xy = None
    assert not reachable(entry, (0.0, 0.0), 12.0, 3.0, 10.0)


def test_a_crew_member_confirmed_near_a_hidden_one_is_not_taken_for_them(trajectory, measure):
    """People are tracked by position alone and walk at a few metres a second: a person confirmed
    6 m from where a walking crew member went out of sight (well within what an aircraft could
    cover in the time) starts a track of their own."""
    walker = trajectory([(0, 100.0, 0.0, 0), (30, 130.0, 0.0, 0)])
    other = trajectory([(0, 105.0, 3.0, 90), (30, 105.0, 33.0, 90)])
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True))
    for t in np.arange(0.0, 6.0, 0.2):
        detections = [measure(walker(t), class_name="person", detection_id="a")] if t < 3.0 else []
        if t >= 3.0:
            detections.append(measure(other(t), class_name="person", detection_id="b"))
        poses = tracker.update(float(t), detections)
    people = [p for p in poses if p.state != "tentative"]
    assert len({p.id for p in people}) == 2
    walker_track = min(people, key=lambda p: math.hypot(p.x - walker(6.0)[0], p.y))
    assert walker_track.state == "coasting"
