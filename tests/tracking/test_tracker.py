"""The deck tracker: identities through occlusion and crossings, birth/death, ByteTrack, parking."""

from __future__ import annotations

import math

import motmetrics
import numpy as np
import pytest

from patriot.errors import PatriotError
from patriot.records import DeckPose, wrap_deg
from patriot.tracking import ConstantVelocityPoseFilter, DeckTracker, FilterConfig, TrackerConfig
from patriot.tracking.tracker import position_sigma_m

FPS = 10.0


def times(duration_s: float) -> np.ndarray:
    return np.arange(round(duration_s * FPS)) / FPS


def by_id(reported: list[DeckPose]) -> dict[str, DeckPose]:
    return {pose.id: pose for pose in reported}


def test_occlusion_gap_keeps_the_id_and_predicts_the_straight_path(trajectory, measure):
    path = trajectory(
        [
            (0, 100, -5, 20),
            (15, 100 + 45 * math.cos(math.radians(20)), -5 + 45 * math.sin(math.radians(20)), 20),
        ]
    )
    tracker = DeckTracker(TrackerConfig(max_coast_s=5.0))
    ids, gap_errors = set(), []
    for t in times(15):
        hidden = 6.0 <= t < 9.0  # behind the island
        reported = tracker.update(t, [] if hidden else [measure(path(t))])
        if t < 0.25:
            continue
        assert len(reported) == 1
        (track,) = reported
        ids.add(track.id)
        x, y, yaw = path(t)
        if hidden:
            assert track.predicted is True and track.state == "coasting"
            assert track.last_seen_t == pytest.approx(5.9)
            gap_errors.append((math.hypot(track.x - x, track.y - y), abs(wrap_deg(track.yaw_deg - yaw))))
        else:
            assert track.predicted is False and track.state == "confirmed"
    assert len(ids) == 1
    gap_errors = np.array(gap_errors)
    assert len(gap_errors) == 30
    assert gap_errors[:, 0].max() < 2.0  # metres, after 3 s unseen at 3 m/s
    assert gap_errors[:, 1].max() < 3.0  # degrees: 3 s of the yaw-rate estimate's error


@pytest.mark.parametrize("crossing_deg", [30.0, 12.0])
def test_crossing_paths_keep_their_ids(trajectory, measure, crossing_deg):
    speed, meet_t, meet = 4.0, 10.0, np.array([150.0, 0.0])
    heading = math.radians(crossing_deg)
    along = np.array([speed * meet_t, 0.0])
    a = trajectory([(0, *(meet - along), 0.0), (20, *(meet + along), 0.0)])
    offset = np.array([0.0, 1.8])  # closest approach ~1.8 m (centre to centre)
    direction = np.array([math.cos(heading), math.sin(heading)]) * speed * meet_t
    b = trajectory(
        [(0, *(meet + offset - direction), crossing_deg), (20, *(meet + offset + direction), crossing_deg)]
    )

    # tow tractors: two aircraft never pass 1.8 m apart (their footprints would be one airframe's)
    tracker = DeckTracker()
    accumulator = motmetrics.MOTAccumulator(auto_id=True)
    numbers: dict[str, int] = {}
    closest = np.inf
    for t in times(20):
        truth = {1: a(t), 2: b(t)}
        closest = min(closest, math.dist(truth[1][:2], truth[2][:2]))
        reported = tracker.update(
            t, [measure(truth[1], class_name="tractor"), measure(truth[2], class_name="tractor")]
        )
        truth_xy = np.array([truth[1][:2], truth[2][:2]])
        track_xy = np.array([[p.x, p.y] for p in reported]).reshape(-1, 2)
        distances = motmetrics.distances.norm2squared_matrix(truth_xy, track_xy, max_d2=1.0)
        accumulator.update([1, 2], [numbers.setdefault(p.id, len(numbers)) for p in reported], distances)
    assert closest < 2.0
    summary = motmetrics.metrics.create().compute(
        accumulator, metrics=["num_switches", "mota", "num_false_positives"], name="crossing"
    )
    assert summary["num_switches"].iloc[0] == 0
    assert summary["num_false_positives"].iloc[0] == 0
    assert summary["mota"].iloc[0] > 0.98  # only the frames before confirmation are missed
    assert len(numbers) == 2


def test_birth_needs_confirmation_and_a_spurious_detection_never_confirms(trajectory, measure, rng):
    tracker = DeckTracker(TrackerConfig(confirm_hits=3, confirm_window=5))
    parked = trajectory([(0, 60, 10, 90)])
    for step, t in enumerate(times(6)):
        detections = [measure(parked(t))]
        if step in (10, 30, 31):  # clutter: single or paired flukes at random places
            detections.append(measure((rng.uniform(150, 250), rng.uniform(-20, 20), 0.0), confidence=0.95))
        reported = tracker.update(t, detections)
        if step < 2:  # two hits so far: tentative, not reported
            assert reported == []
            assert [track.state for track in tracker.tracks] == ["tentative"]
        else:  # confirmed on the third hit, and only the aircraft is ever reported
            assert len(reported) == 1 and reported[0].state == "confirmed"
            assert math.hypot(reported[0].x - 60, reported[0].y - 10) < 0.8
    # the flukes were tentative for a few steps and then dropped
    assert [track.state for track in tracker.tracks] == ["confirmed"]
    assert len({track.id for track in tracker.tracks}) == 1

    at_start = DeckTracker(TrackerConfig(confirm_at_start=True))
    assert [p.state for p in at_start.update(0.0, [measure(parked(0.0))])] == ["confirmed"]
    assert at_start.update(0.1, [measure(parked(0.1)), measure((200.0, 0.0, 0.0))])[-1].id == "T001"
    assert [track.state for track in at_start.tracks] == ["confirmed", "tentative"]

    cluttered = DeckTracker()
    cells = rng.permutation(40 * 10)  # a 7 m grid (> the 3 m gate): flukes never land twice close
    for step, t in enumerate(times(10)):
        flukes = [
            measure((10.0 + 7.0 * (cell % 40), -33.0 + 7.0 * (cell // 40), 0.0), confidence=0.99)
            for cell in cells[3 * step : 3 * step + 3]
        ]
        assert cluttered.update(t, flukes) == []
    assert all(track.state == "tentative" for track in cluttered.tracks)
    assert len(cluttered.tracks) <= 3 * 3  # none outlives its confirmation window


@pytest.mark.parametrize("moving", [True, False])
def test_death_after_the_maximum_coast_time(trajectory, measure, moving):
    config = TrackerConfig(max_coast_s=2.0, max_coast_stationary_s=4.0)
    end = (130, 0, 0) if moving else (100, 0, 0)
    path = trajectory([(0, 100, 0, 0), (10, *end)])
    tracker = DeckTracker(config)
    for t in times(5):
        tracker.update(t, [measure(path(t), sigma_m=0.05, sigma_deg=0.1)])
    assert tracker.tracks[0].stationary is (not moving)
    limit = config.max_coast_s if moving else config.max_coast_stationary_s
    last_seen = times(5)[-1]
    for t in np.arange(5.0, 12.0, 0.1):
        reported = tracker.update(t, [])
        if t - last_seen <= limit - 1e-9:
            assert len(reported) == 1 and reported[0].state == "coasting"
            assert reported[0].confidence < 0.9  # fades while unseen
        elif t - last_seen > limit + 1e-9:
            assert reported == [] and tracker.tracks == []


def test_bytetrack_second_pass_keeps_a_track_but_never_starts_one(trajectory, measure):
    path = trajectory([(0, 80, 0, 0), (30, 170, 0, 0)])
    elsewhere = trajectory([(0, 250, 20, 180)])

    def run(config: TrackerConfig) -> tuple[list[list[DeckPose]], DeckTracker]:
        tracker, history = DeckTracker(config), []
        for t in times(20):
            confidence = 0.9 if t < 3.0 else 0.3  # the aircraft becomes hard to see
            detections = [measure(path(t), confidence=confidence), measure(elsewhere(t), confidence=0.3)]
            history.append(tracker.update(t, detections))
        return history, tracker

    history, tracker = run(TrackerConfig(max_coast_s=2.0, high_confidence=0.5, low_confidence=0.1))
    assert all(len(reported) == 1 for reported in history[3:])
    assert len({reported[0].id for reported in history[3:]}) == 1
    assert all(reported[0].predicted is False for reported in history[3:])
    assert [track.state for track in tracker.tracks] == ["confirmed"]  # the 0.3 one never started one
    final = history[-1][0]
    assert math.hypot(final.x - path(times(20)[-1])[0], final.y) < 1.0

    # without the second pass (low detections dropped), the same track dies after coasting 2 s
    history, tracker = run(TrackerConfig(max_coast_s=2.0, high_confidence=0.5, low_confidence=0.5))
    assert history[-1] == [] and tracker.tracks == []


def test_parked_aircraft_neither_jitters_nor_drifts(trajectory, measure):
    parked = trajectory([(0, 210.0, -14.0, 135.0)])
    tracker = DeckTracker(TrackerConfig(max_coast_s=2.0, max_coast_stationary_s=60.0))
    raw, filtered = [], []
    for t in times(20):
        detection = measure(parked(t), sigma_m=0.3, sigma_deg=1.0)
        reported = tracker.update(t, [detection])
        if t >= 4.0:  # settled
            raw.append([detection.x, detection.y, detection.yaw_deg])
            filtered.append([reported[0].x, reported[0].y, reported[0].yaw_deg])
    raw, filtered = np.array(raw), np.array(filtered)
    truth = np.array(parked(0.0))
    assert tracker.tracks[0].stationary
    np.testing.assert_array_less(filtered.std(axis=0), 0.2 * raw.std(axis=0))  # >= 5x less jitter
    assert np.abs(filtered[:, :2] - truth[:2]).max() < 0.3  # never farther off than one raw sigma
    assert np.abs(filtered[:, 2] - truth[2]).max() < 1.0

    last = filtered[-1]
    track_id = tracker.tracks[0].id
    for t in np.arange(20.0, 30.05, 0.1):  # 10 s hidden (e.g. behind another aircraft)
        (coasting,) = tracker.update(t, [])
        assert coasting.id == track_id and coasting.predicted is True
        assert math.hypot(coasting.x - last[0], coasting.y - last[1]) < 0.02
        assert abs(wrap_deg(coasting.yaw_deg - last[2])) < 0.05


def test_a_parked_aircraft_that_starts_to_taxi_is_followed(trajectory, measure):
    path = trajectory([(0, 100, 0, 0), (8, 100, 0, 0), (16, 124, 0, 0)])
    tracker = DeckTracker()
    errors = []
    for t in times(16):
        (track,) = tracker.update(t, [measure(path(t), sigma_m=0.1, sigma_deg=0.2)]) or (None,)
        if t == pytest.approx(7.9):
            assert tracker.tracks[0].stationary
        if track is not None:
            errors.append(math.hypot(track.x - path(t)[0], track.y - path(t)[1]))
    assert not tracker.tracks[0].stationary
    assert tracker.tracks[0].velocity[0] == pytest.approx(3.0, abs=0.3)
    assert max(errors) < 1.0


def test_a_turn_starting_between_frames_is_followed_at_once(trajectory, measure):
    """Taxiing straight, then turning at 35 deg/s from one frame to the next (a scenario keyframe):
    with accurate measurements the reported heading never strays past the 0.5 deg spec."""
    path = trajectory([(0, 100, 0, 0), (6, 124, 0, 0), (8, 130, 4, -70)])
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True))
    worst = 0.0
    for t in times(8):
        (track,) = tracker.update(t, [measure(path(t), sigma_m=0.03, sigma_deg=0.1)])
        if t > 1.0:
            worst = max(worst, abs(wrap_deg(track.yaw_deg - path(t)[2])))
    assert worst < 0.5


def test_yaw_is_filtered_through_plus_minus_180(trajectory, measure):
    # pivoting on the spot through 180 deg at 15 deg/s
    path = trajectory([(0, 50, 5, 120), (16, 50, 5, 120 + 240)])
    tracker = DeckTracker()
    for t in times(16):
        reported = tracker.update(t, [measure(path(t), sigma_m=0.05, sigma_deg=0.2)])
        if t >= 1.0:
            assert -180.0 < reported[0].yaw_deg <= 180.0
            assert abs(wrap_deg(reported[0].yaw_deg - path(t)[2])) < 1.0


def test_people_are_tracked_by_position_only(trajectory, measure, rng):
    walk = trajectory([(0, 150, 0, 0), (10, 160, 5, 0)])
    tracker = DeckTracker()
    for t in times(10):
        person = measure(walk(t), sigma_m=0.2, class_name="person")
        person.yaw_deg = float(rng.uniform(-180, 180))  # headings of people are noise
        reported = tracker.update(t, [person])
    (track,) = reported
    assert track.class_name == "person" and track.yaw_deg is None
    assert math.hypot(track.x - 160, track.y - 5) < 0.5
    assert math.isinf(track.covariance[2, 2])
    assert track.to_json()["yaw_deg"] is None


def test_custom_filter_factory_is_used(measure):
    made = []

    def factory(first, config):
        made.append(first)
        return ConstantVelocityPoseFilter(first, config)

    tracker = DeckTracker(filter_factory=factory)
    tracker.update(0.0, [measure((10, 0, 0)), measure((40, 0, 0))])
    assert [round(m.x, -1) for m in made] == [10, 40]


def test_bad_input_is_reported_in_one_line(measure):
    tracker = DeckTracker()
    tracker.update(1.0, [measure((10, 0, 0))])
    with pytest.raises(PatriotError, match="time"):
        tracker.update(0.5, [])
    bad = measure((10, 0, 0))
    bad.x = math.nan
    with pytest.raises(PatriotError, match="detection 0"):
        tracker.update(2.0, [bad])
    with pytest.raises(PatriotError, match="confirm_hits"):
        TrackerConfig(confirm_hits=6, confirm_window=5)
    with pytest.raises(PatriotError, match="max_coast_s"):
        TrackerConfig(max_coast_s=-1.0)


def test_track_reports_the_wing_state_its_measurements_settle_on(trajectory, measure):
    """Wings folded for 4 s, then spread: the reported state follows within the number of measured
    steps that turn a saturated belief over, ln 2 / −ln(forgetting) (23 at 0.97), and the
    reported probability is the belief's: at least ½, near 1 once settled."""
    path = trajectory([(0, 100, 0, 0), (8, 110, 0, 0)])
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True))
    forgetting = tracker.config.type_belief.forgetting
    turnover = math.ceil(math.log(2.0) / -math.log(forgetting))
    reported_wings = []
    for t in times(8):
        detection = measure(path(t))
        detection.wings = "folded" if t < 4 else "spread"
        (track,) = tracker.update(t, [detection])
        reported_wings.append(track.wings)
        assert 0.5 <= track.wings_confidence <= 1.0
    assert reported_wings[:40] == ["folded"] * 40
    change = reported_wings.index("spread")
    assert 40 < change <= 40 + turnover
    assert reported_wings[change:] == ["spread"] * (80 - change)
    assert track.wings_confidence > 0.99  # 40 steps at ln 4 each, forgetting 0.97: 1 − 1e-8


def test_predictions_extrapolate_without_changing_the_tracker():
    def run(ask: bool) -> list[DeckPose]:
        tracker = DeckTracker(TrackerConfig(confirm_at_start=True))
        assert tracker.predictions(0.0) == []
        for t in times(2.0):
            tracker.update(t, [DeckPose("a", "fa18", 100 + 3 * t, 5.0, 10.0)])
            if ask:
                ahead = tracker.predictions(t + 0.5)
                if t > 1.0:  # the filter has the 3 m/s by now
                    assert len(ahead) == 1 and ahead[0].x == pytest.approx(100 + 3 * (t + 0.5), abs=0.1)
                    assert ahead[0].yaw_deg == pytest.approx(10.0, abs=0.1)
        return tracker.update(2.0, [DeckPose("a", "fa18", 106.0, 5.0, 10.0)])

    asked, plain = run(True), run(False)
    assert [(p.id, p.x, p.y, p.yaw_deg) for p in asked] == [(p.id, p.x, p.y, p.yaw_deg) for p in plain]


def test_a_moving_track_stops_coasting_once_its_position_is_lost(trajectory, measure):
    """Coasting ends when the predicted position's σ passes ``max_coast_sigma_m``, long before
    ``max_coast_s`` for a track whose velocity a few noisy detections hardly fixed; a well
    measured aircraft on the same path still coasts through a 3 s occlusion."""
    path = trajectory([(0, 100, 0, 0), (20, 160, 0, 0)])  # 3 m/s along +x
    config = TrackerConfig(max_coast_s=10.0, max_coast_sigma_m=3.0)
    lifetimes = {}
    for label, sigma_m in (("noisy", 1.5), ("precise", 0.05)):
        tracker = DeckTracker(config)
        for t in times(2.0):
            tracker.update(t, [measure(path(t), sigma_m=sigma_m, sigma_deg=2.0)])
        assert tracker.tracks[0].stationary is False
        coasted = 0.0
        for t in np.arange(2.0, 12.0, 0.1):
            reported = tracker.update(t, [])
            if not reported:
                break
            assert position_sigma_m(reported[0].covariance) <= config.max_coast_sigma_m
            coasted = t - 1.9
        lifetimes[label] = coasted
    assert 0.0 < lifetimes["noisy"] < 0.5 * config.max_coast_s
    assert lifetimes["precise"] > 3.0


def test_an_aircraft_whose_type_the_detector_confuses_keeps_one_track(trajectory, measure):
    """Detections of one aircraft called an F/A-18 in most frames and an E-2 in some associate with
    the same track (aircraft types are interchangeable), which reports the type voted for most; a
    person there is never an aircraft's detection."""
    path = trajectory([(0, 100, 0, 0), (10, 130, 0, 0)])
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True))
    for step, t in enumerate(times(4.0)):
        reported = tracker.update(t, [measure(path(t), class_name="e2" if step % 4 == 1 else "fa18")])
    assert len(tracker.tracks) == 1 and [pose.class_name for pose in reported] == ["fa18"]
    tracker.update(4.0, [measure(path(4.0), class_name="person")])
    assert sorted(track.class_name for track in tracker.tracks) == ["fa18", "person"]  # its own track
    # with every class its own kind (one class a track) and no footprint rule, the aircraft splits
    strict = DeckTracker(TrackerConfig(confirm_at_start=True, kind=lambda name: name, footprint_rules=False))
    for step, t in enumerate(times(4.0)):
        strict.update(t, [measure(path(t), class_name="e2" if step % 4 == 1 else "fa18")])
    assert len(strict.tracks) > 1


@pytest.mark.parametrize("gate_on_innovation", [True, False])
def test_noisy_detections_of_a_well_tracked_aircraft_keep_one_track(trajectory, measure, gate_on_innovation):
    # a taxiing aircraft seen with 2 m of noise (and a covariance that says so): the track's own σ
    # soon falls under a metre, so a gate on it alone (3 m) misses a third of the detections, each
    # one of which starts a track of its own
    # (one airframe one aircraft would also cut those tracks: off here, to see the gate alone)
    path = trajectory([(0, 50, 0, 0), (20, 150, 0, 0)])
    config = TrackerConfig(
        confirm_at_start=True, gate_on_innovation=gate_on_innovation, footprint_rules=False
    )
    tracker = DeckTracker(config)
    ids: set[str] = set()
    for t in times(20):
        reported = tracker.update(t, [measure(path(t), sigma_m=2.0, sigma_deg=3.0)])
        ids |= {pose.id for pose in reported}
    if gate_on_innovation:
        assert ids == {"T001"}
        assert position_sigma_m(tracker.tracks[0].covariance) < 1.0
    else:
        assert len(ids) > 1


@pytest.mark.parametrize("max_yaw_rate_dps", [40.0, 1e9])
def test_a_precise_correction_is_not_taken_for_a_turn(trajectory, measure, max_yaw_rate_dps):
    """encdec on the built-in scenario: a stretch of network-only headings biased by +25°, then one
    outline-refined heading (σ 0.2°) puts the track right, then a biased one again. A jump larger
    than any aircraft turns in one frame (max_yaw_rate_dps × dt) is a correction of the pose, not a
    turn: the yaw rate is not widened, and the next biased heading barely moves the track. Widening
    the rate by the jump (max_yaw_rate_dps = inf) lets that one heading drag the track most of
    the way to its bias."""
    path = trajectory([(0, 100, 0, 30), (10, 130, 0, 30)])
    config = TrackerConfig(confirm_at_start=True)
    config.filter.max_yaw_rate_dps = max_yaw_rate_dps
    tracker = DeckTracker(config)
    dt = 0.2
    for t in np.arange(0.0, 3.0, dt):
        biased = measure(path(t), sigma_m=0.3, sigma_deg=8.0)
        biased.yaw_deg = wrap_deg(path(t)[2] + 25.0)  # the network's bias, the same frame after frame
        tracker.update(t, [biased])
    (track,) = tracker.update(3.0, [measure(path(3.0), sigma_m=0.05, sigma_deg=0.2)])
    assert abs(wrap_deg(track.yaw_deg - path(3.0)[2])) < 1.0
    biased = measure(path(3.2), sigma_m=0.3, sigma_deg=8.0)
    biased.yaw_deg = wrap_deg(path(3.2)[2] + 25.0)
    (track,) = tracker.update(3.2, [biased])
    error = abs(wrap_deg(track.yaw_deg - path(3.2)[2]))
    if max_yaw_rate_dps < 1e6:
        assert error < 2.0
    else:
        assert error > 10.0


# --- a slow live loop: one time step a second or slower ------------------------------------------
def test_a_taxiing_aircraft_measured_once_a_second_is_never_taken_for_parked(trajectory, measure):
    """A turn, then straight, measured once a second (a slow live loop): the filter follows the
    precise measurements and the aircraft is never parked. Right after a turn the widened rates
    make the aircraft look "not significantly moving"; a rule counting seconds alone would park it
    on that one measurement and leave it metres and degrees behind."""
    path = trajectory([(0, 240, -20, 10), (5, 262, -16, 10), (9, 278, -6, 60), (16, 290, 18, 80)])
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True))
    worst_m, worst_deg = 0.0, 0.0
    for t in np.arange(17.0):
        (track,) = tracker.update(t, [measure(path(t), sigma_m=0.03, sigma_deg=0.1)])
        assert not tracker.tracks[0].stationary, f"parked at t={t}"
        x, y, yaw = path(t)
        worst_m = max(worst_m, math.hypot(track.x - x, track.y - y))
        worst_deg = max(worst_deg, abs(wrap_deg(track.yaw_deg - yaw)))
    # the measurements' σ is 3 cm / 0.1°: a filter that follows them stays well inside 1 m / 0.5°
    assert worst_m < 0.3 and worst_deg < 0.5


def test_a_parked_aircraft_measured_once_a_second_is_still_parked(trajectory, measure):
    path = trajectory([(0, 100, 0, 30), (10, 100, 0, 30)])
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True))
    parked_at = None
    for t in np.arange(10.0):
        tracker.update(t, [measure(path(t), sigma_m=0.05, sigma_deg=0.2)])
        if parked_at is None and tracker.tracks[0].stationary:
            parked_at = t
    # three measurements in a row (stationary_after_updates) a second apart: parked from t = 2 s
    # or 3 s (the first measurement starts the track, its velocity not yet known)
    assert parked_at is not None and parked_at <= 3.0


@pytest.mark.parametrize("step_s", [1.0, 2.0])
def test_an_aircraft_that_arrives_taxiing_is_confirmed_at_a_slow_rate(trajectory, measure, step_s):
    """An aircraft appears mid-run taxiing at 4 m/s and is measured every ``step_s`` seconds: 4–8 m
    between sightings, beyond the 3 m base gate of a tentative track, whose gate grows with the
    time since its last sighting (``tentative_speed_mps``). Without that growth it is never confirmed."""
    path = trajectory([(0, 200, 0, 0), (30, 320, 0, 0)])
    steps = np.arange(0.0, 20.0, step_s)
    for speed, confirmed_expected in ((10.0, True), (0.0, False)):
        tracker = DeckTracker(TrackerConfig(tentative_speed_mps=speed))
        reported = [tracker.update(t, [measure(path(t))]) for t in steps]
        ids = {pose.id for poses in reported for pose in poses}
        assert (len(ids) == 1) is confirmed_expected, (speed, ids)
        if confirmed_expected:
            assert reported[-1] and reported[-1][0].state == "confirmed"


def _slow_loop_counts(path, measure, config: TrackerConfig) -> dict[str, int]:
    """motmetrics' identity switches, misses and false tracks of one aircraft on ``path``
    measured every 2 s (a match within 1 m, the pose spec)."""
    tracker = DeckTracker(config)
    accumulator = motmetrics.MOTAccumulator(auto_id=True)
    track_numbers: dict[str, int] = {}
    for t in np.arange(0.0, 20.0, 2.0):
        reported = tracker.update(t, [measure(path(t), sigma_m=0.05, sigma_deg=0.2)])
        x, y, _ = path(t)
        hypotheses = [track_numbers.setdefault(p.id, len(track_numbers)) for p in reported]
        squared = np.array([[(p.x - x) ** 2 + (p.y - y) ** 2 for p in reported]]).reshape(1, -1)  # m²
        accumulator.update([0], hypotheses, np.where(squared <= 1.0, squared, np.nan))
    names = ["num_switches", "num_misses", "num_false_positives"]
    summary = motmetrics.metrics.create().compute(accumulator, metrics=names)
    return {name: int(summary[name].iloc[0]) for name in names}


def test_a_turn_between_slow_steps_keeps_the_track(trajectory, measure):
    """Taxiing east at 5 m/s, then a 90-degree turn at 15 deg/s, measured every 2 s: the first
    sighting in the turn is about 5 m and 30 degrees from the constant-velocity prediction. The
    gates, grown by what an aircraft can do in 2 s, take it; fixed 3 m gates lose the aircraft."""
    path = trajectory([(0, 200, 0, 0), (6, 230, 0, 0), (9, 240, 5, 45), (12, 244, 15, 90), (20, 244, 45, 90)])
    grown = _slow_loop_counts(path, measure, TrackerConfig(confirm_at_start=True))
    assert grown == {"num_switches": 0, "num_misses": 0, "num_false_positives": 0}
    fixed = TrackerConfig(
        confirm_at_start=True, gate_speed_mps=0.0, gate_yaw_rate_dps=0.0, tentative_speed_mps=0.0
    )
    assert _slow_loop_counts(path, measure, fixed)["num_misses"] >= 3


def turning_path(turn_start_s: float, turn_end_s: float, rate_dps: float, speed_mps: float = 3.0):
    """Keyframes every 0.05 s of a taxi at ``speed_mps`` heading 0°, turning at ``rate_dps`` from
    ``turn_start_s`` to ``turn_end_s`` (the arc integrated in 1 ms steps), for 12 s."""
    keys, x, y = [], 100.0, 0.0
    fine = np.arange(0.0, 12.0 + 1e-9, 0.001)
    for index, t in enumerate(fine):
        heading = rate_dps * float(np.clip(t - turn_start_s, 0.0, turn_end_s - turn_start_s))
        if index % 50 == 0:
            keys.append((t, x, y, heading))
        x += speed_mps * math.cos(math.radians(heading)) * 0.001
        y += speed_mps * math.sin(math.radians(heading)) * 0.001
    return keys


@pytest.mark.parametrize("turn_end_s", [6.0, 9.0])
def test_a_turn_rate_decays_while_coasting_rather_than_running_the_heading_away(
    trajectory, measure, turn_end_s
):
    """A 20°/s turn from t = 3 s, last measured at 4.9 s, unseen until 7 s. The first unseen step
    extrapolates (0.1 s, 2°), then the rate decays (τ = 1 s): by 6.9 s the track has turned
    2 + 20·(1 − e^−1.9) = 19.0°, by 6.0 s 2 + 20·(1 − e^−1) = 14.6°. A turn that ends at 6 s, in
    the gap, turns the truth 22° by then and no more: the decayed heading is 7.4° behind at 6.0 s
    and 3° ahead at 6.9 s, while extrapolated it runs to 40°, 18° off. A turn that goes on (to
    9 s) turns 40° by 6.9 s: extrapolation is right, the decay 21° short, the price of the rule."""
    worst, last = {}, {}
    for label, tau in (("decayed", 1.0), ("extrapolated", 0.0)):
        path = trajectory(turning_path(3.0, turn_end_s, 20.0))
        config = TrackerConfig(confirm_at_start=True, filter=FilterConfig(coast_yaw_rate_decay_s=tau))
        tracker = DeckTracker(config)
        gap, ids = [], set()
        for t in times(9.0):
            hidden = 5.0 <= t < 7.0
            reported = tracker.update(t, [] if hidden else [measure(path(t))])
            ids |= {p.id for p in reported}
            if hidden:
                (track,) = reported
                gap.append(abs(wrap_deg(track.yaw_deg - path(t)[2])))
        assert len(ids) == 1  # found again after the gap
        worst[label], last[label] = max(gap), gap[-1]
    # the filter's heading and rate at 4.9 s are within ~0.5° and ~0.3°/s (measured σ 0.5° at
    # 10 Hz for 2 s of turn): 0.6° more over 2 s, so 1.5° on the computed errors suffices
    if turn_end_s == 6.0:
        assert worst["decayed"] < 7.4 + 1.5 and last["decayed"] < 3.0 + 1.5
        assert worst["extrapolated"] > 18.0 - 1.5
    else:
        assert worst["extrapolated"] < 1.5
        assert worst["decayed"] < 21.0 + 1.5
