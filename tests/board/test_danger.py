"""Danger areas and alerts: the geometry against explicit rigid-motion formulas, and the alert
events (one start, one end) through the board's service."""

from __future__ import annotations

import json
import math
import sqlite3

import numpy as np
import pytest

from patriot.board.danger import active_areas, alert_transitions
from patriot.board.danger_rules import (
    cone,
    load_rules,
    rectangle,
    rules_from_json,
    sector,
    signed_distance,
    to_deck,
)
from patriot.board.log_records import Event
from patriot.board.schemas import MarkersIn
from patriot.board.service import BoardService
from patriot.board.state import BoardState
from patriot.board.store import EventStore
from patriot.errors import PatriotError
from tests.board.conftest import old_log_schema, pose, record

RULES = load_rules()
# The F/A-18's left intake lip in its model frame [m], as the data file places it.
FA18_INTAKE = np.array(RULES.aircraft["fa18"][0].polygons[0][0])


def ahead_of_lip(metres: float) -> tuple[float, float]:
    """The model-frame point ``metres`` ahead of the F/A-18's left intake lip."""
    return (float(FA18_INTAKE[0]) + metres, float(FA18_INTAKE[1]))


def person(asset_id: str, x: float, y: float) -> dict:
    return pose(asset_id, x, y, yaw=None, cls="person", role="yellow")


def body_to_deck(point, x, y, yaw_deg):
    """The reference placement: a model-frame point at the pose (x, y, yaw), by the formula."""
    yaw = math.radians(yaw_deg)
    px, py = point
    return (x + px * math.cos(yaw) - py * math.sin(yaw), y + px * math.sin(yaw) + py * math.cos(yaw))


class Feed:
    """A picture fed record by record, as the board applies the log (no store, no alerts logged)."""

    def __init__(self) -> None:
        self.state = BoardState()
        self.seq = 0

    def apply(self, kind: str, payload: dict, t: float) -> None:
        self.seq += 1
        self.state.apply(Event(self.seq, t, 1.0e9 + t, kind, payload))

    def poses(self, frame: int, t: float, *assets: dict) -> None:
        self.apply("poses", record(frame, t, *assets), t)


def taxi(feed: Feed, heading_deg: float, speed: float, steps: int, *others_at) -> tuple[float, float]:
    """An F/A-18 (id AC1) rolling along its heading at ``speed`` m/s from (150, 0), 10 records a
    second; ``others_at(x, y)`` gives the other assets of each record from its pose. Returns its
    last position."""
    yaw = math.radians(heading_deg)
    for frame in range(steps):
        t = frame * 0.1
        x, y = 150.0 + speed * t * math.cos(yaw), speed * t * math.sin(yaw)
        feed.poses(frame, t, pose("AC1", x, y, heading_deg), *(make(x, y) for make in others_at))
    return x, y


def kinds_alerted(feed: Feed, deck) -> list[str]:
    return sorted(e["kind"] for e in alert_transitions(feed.state, deck) if e["action"] == "start")


# ---------------------------------------------------------------- geometry


@pytest.mark.parametrize("heading", [0.0, 37.0, -120.0])
def test_a_person_2_m_ahead_of_a_taxiing_fa18_intake_is_alerted_30_m_is_not(deck, heading):
    ahead = ahead_of_lip(2.0)
    far = ahead_of_lip(30.0)

    def near_person(x, y):
        return person("P1", *body_to_deck(ahead, x, y, heading))

    def far_person(x, y):
        return person("P2", *body_to_deck(far, x, y, heading))

    feed = Feed()
    taxi(feed, heading, 1.0, 20, near_person, far_person)
    starts = [e for e in alert_transitions(feed.state, deck) if e["action"] == "start"]
    assert [(e["kind"], e["source"], e["person"], e["role"]) for e in starts] == [
        ("intake", "AC1", "P1", "yellow")
    ]
    # 2 m ahead of the lip, in a 4.6 m semicircle centred on it: 2.6 m from its arc and 2 m from its
    # diameter (the payload keeps millimetres)
    assert starts[0]["depth_m"] == pytest.approx(2.0, abs=1e-3)


def test_a_parked_fa18_raises_no_alert_however_close_the_person(deck, rng):
    """Parked: the tracker's few centimetres of jitter are not motion."""
    feed = Feed()
    for frame in range(50):
        jitter = rng.normal(0.0, 0.03, 2)
        feed.poses(
            frame, frame * 0.1, pose("AC1", 150.0 + jitter[0], jitter[1], 0.0), person("P1", 150.0 + 3.5, 1.4)
        )
    assert feed.state.danger.motion["AC1"].speed < 0.2
    assert active_areas(feed.state, deck) == [] and alert_transitions(feed.state, deck) == []


def test_the_engine_turning_marker_activates_a_parked_aircraft(deck):
    feed = Feed()
    behind = body_to_deck((-8.55 - 20.0, 0.0), 150.0, 0.0, 0.0)  # 20 m aft of the nozzles
    feed.poses(0, 0.0, pose("AC1", 150.0, 0.0, 0.0), person("P1", *behind))
    assert alert_transitions(feed.state, deck) == []
    feed.apply("markers", {"id": "AC1", **MarkersIn(engine_turning=True).model_dump(exclude_none=True)}, 0.0)
    assert kinds_alerted(feed, deck) == ["exhaust"]


def test_taxi_hold_then_inactive(deck):
    """A taxiing aircraft that stops keeps its areas for taxi_hold_s, then they go."""
    feed = Feed()
    x, y = taxi(feed, 0.0, 1.0, 20)
    assert {a.kind for a in active_areas(feed.state, deck)} == {"intake", "exhaust"}
    t = 1.9
    while t < 1.9 + RULES.taxi_hold_s - 0.2:
        t += 0.1
        feed.poses(int(t * 10), t, pose("AC1", x, y, 0.0))
    assert active_areas(feed.state, deck) != []
    t += 1.0
    feed.poses(int(t * 10), t, pose("AC1", x, y, 0.0))
    assert active_areas(feed.state, deck) == []


def test_rotated_rectangle_matches_the_rigid_motion_of_the_axis_aligned_one():
    box = rectangle([3.0, -1.0], 4.0, 2.0, 30.0)
    local = np.array([[2.0, 1.0], [-2.0, 1.0], [-2.0, -1.0], [2.0, -1.0]])
    expected = [body_to_deck(p, 3.0, -1.0, 30.0) for p in local]
    assert sorted(map(tuple, np.round(box, 4))) == sorted(map(tuple, np.round(expected, 4)))


def test_sector_and_cone_edges():
    semicircle = sector([0.0, 0.0], 4.6, 0.0, 90.0)
    assert signed_distance(semicircle, 4.5, 0.0) > 0 > signed_distance(semicircle, 4.7, 0.0)
    assert signed_distance(semicircle, 0.05, 4.5) > 0 > signed_distance(semicircle, -0.05, 4.5)
    disc = sector([1.0, 1.0], 2.0, 0.0, 180.0)
    # the chord of a 7.5 degree step sags r (1 - cos 3.75 deg) = 4.3 mm inside the circle
    for angle in np.radians([0, 100, 200, 300]):
        inner = (1.0 + 1.99 * math.cos(angle), 1.0 + 1.99 * math.sin(angle))
        outer = (1.0 + 2.01 * math.cos(angle), 1.0 + 2.01 * math.sin(angle))
        assert signed_distance(disc, *inner) > 0 > signed_distance(disc, *outer)
    trapezoid = cone([0.0, 0.0], 180.0, 3.0, 30.0, 15.0)
    half = 1.5 + 30.0 * math.tan(math.radians(15.0))
    assert signed_distance(trapezoid, -29.9, half - 0.1) > 0 > signed_distance(trapezoid, -29.9, half + 0.1)
    assert signed_distance(trapezoid, 0.5, 0.0) < 0  # nothing ahead of the nozzles


def test_to_deck_places_each_vertex_by_the_pose():
    polygon = np.array([[1.0, 0.0], [0.0, 2.0], [-1.0, -1.0]])
    placed = to_deck(polygon, 100.0, -5.0, 90.0)
    assert placed == pytest.approx(np.array([body_to_deck(p, 100.0, -5.0, 90.0) for p in polygon]))


def test_a_moving_tractor_alerts_the_person_in_its_path_only(deck):
    feed = Feed()
    for frame in range(15):
        t = frame * 0.1
        feed.poses(
            frame, t, pose("TR1", 120.0, -10.0 + 1.5 * t, None, cls="tractor"),
            person("AHEAD", 120.0, -10.0 + 1.5 * 1.4 + 3.0), person("BEHIND", 120.0, -10.0 - 2.0),
            person("BESIDE", 123.0, -10.0 + 1.5 * 1.4 + 2.0),
        )  # fmt: skip
    starts = [e for e in alert_transitions(feed.state, deck) if e["action"] == "start"]
    assert [(e["kind"], e["person"]) for e in starts] == [("vehicle_path", "AHEAD")]
    stopped = Feed()
    for frame in range(15):
        stopped.poses(
            frame, frame * 0.1, pose("TR1", 120.0, -10.0, None, cls="tractor"), person("P", 120, -7)
        )
    assert alert_transitions(stopped.state, deck) == []


def test_mh60_rotor_only_with_blades_spread(deck):
    beside = body_to_deck((1.7, 7.0), 150.0, 0.0, 0.0)  # 7 m to port of the hub, under the blades
    for wings, expected in (("spread", ["rotor"]), ("folded", [])):
        feed = Feed()
        feed.poses(0, 0.0, pose("H1", 150.0, 0.0, 0.0, cls="mh60", wings=wings), person("P1", *beside))
        feed.apply("markers", {"id": "H1", "engine_turning": True}, 0.0)
        assert kinds_alerted(feed, deck) == expected, wings


def test_the_landing_area_is_an_area_only_while_set_clear(deck):
    landing = np.asarray(deck.raw["landing_area"]["polygon"])
    inside = landing.mean(axis=0)
    feed = Feed()
    feed.poses(0, 0.0, person("P1", *inside))
    assert alert_transitions(feed.state, deck) == []
    feed.apply("danger", {"setting": "landing_area_clear", "value": True, "who": "boss"}, 0.0)
    assert kinds_alerted(feed, deck) == ["landing_area"]


def test_a_bad_danger_file_is_a_one_line_error():
    with pytest.raises(PatriotError, match=r"aircraft.fa18\[0\].shapes\[0\]: unknown shape 'blob'"):
        rules_from_json(
            {"aircraft": {"fa18": [{"kind": "intake", "shapes": [{"shape": "blob"}]}]}, "motion": {},
             "vehicles": {}, "alerts": {}}
        )  # fmt: skip
    with pytest.raises(PatriotError, match="a sector needs 'radius'"):
        rules_from_json(
            {"aircraft": {"x": [{"kind": "k", "shapes": [{"shape": "sector", "centre": [0, 0]}]}]}}
        )


# ---------------------------------------------------------------- alert events through the service


def alert_events(service: BoardService) -> list[tuple[str, str, str | None]]:
    return [(e["action"], e["key"], e["reason"]) for e in service.alerts()["events"]]


def taxi_past(service: BoardService, person_at, frames: range, run: str | None = None) -> None:
    """AC1 taxiing at 1 m/s toward the bow from (150, 0), into run ``run`` (None: the writer's that
    registers none); person P1 at ``person_at(frame, x, y)`` (None: not in the record)."""
    for frame in frames:
        t = frame * 0.1
        x, y = 150.0 + t, 0.0
        where = person_at(frame, x, y)
        assets = [pose("AC1", x, y, 0.0)] + ([] if where is None else [person("P1", *where)])
        service.ingest_poses(record(frame, t, *assets), run)


def test_an_alert_starts_once_and_ends_once(service):

    def walk(frame, x, y):
        if frame < 40:  # 2 m ahead of the lip, keeping pace with the aircraft
            return body_to_deck(ahead_of_lip(2.0), x, y, 0.0)
        if frame < 60:  # at the arc, 0.3 m outside: within the exit margin, the alert holds
            return body_to_deck(ahead_of_lip(4.6 + 0.3), x, y, 0.0)
        if frame < 70:  # 2 m clear of the arc: it ends
            return body_to_deck(ahead_of_lip(6.6), x, y, 0.0)
        return body_to_deck(ahead_of_lip(1.0), x, y, 0.0)  # back in: a new alert

    taxi_past(service, walk, range(80))
    key = "AC1/intake/P1"
    assert alert_events(service) == [
        ("start", key, None),
        ("end", key, "left the area"),
        ("start", key, None),
    ]
    events = service.alerts()["events"]
    assert events[0]["t"] == pytest.approx(0.5)  # speed needs half a 1 s window of poses
    assert events[1]["t"] == pytest.approx(6.0) and events[1]["started_seq"] == events[0]["seq"]
    assert [a["key"] for a in service.alerts()["active"]] == [key]
    assert service.state()["danger"]["people"] == ["P1"]
    assert service.alerts(after_seq=events[1]["seq"])["events"] == events[2:]


def test_an_alert_ends_when_the_person_leaves_the_picture_or_the_area_goes(service):
    taxi_past(
        service, lambda f, x, y: None if f >= 20 else body_to_deck(ahead_of_lip(2.0), x, y, 0.0), range(25)
    )
    assert [r for _, _, r in alert_events(service)] == [None, "person gone"]
    service.set_markers("AC1", MarkersIn(engine_turning=True))
    service.ingest_poses(
        record(
            25, 2.5, pose("AC1", 152.5, 0.0, 0.0), person("P1", *body_to_deck(ahead_of_lip(1.0), 152.5, 0, 0))
        )
    )
    service.set_markers("AC1", MarkersIn(engine_turning=False))  # still within the taxi hold
    service.ingest_poses(
        record(
            100,
            10.0,
            pose("AC1", 152.5, 0.0, 0.0),
            person("P1", *body_to_deck(ahead_of_lip(1.0), 152.5, 0, 0)),
        )
    )
    assert [r for _, _, r in alert_events(service)] == [None, "person gone", None, "area inactive"]


def test_a_restarted_board_neither_repeats_nor_forgets_an_open_alert(db_path, deck):
    board = BoardService(EventStore(db_path), deck=deck, snapshot_every=7)
    ahead = lambda f, x, y: body_to_deck(ahead_of_lip(2.0), x, y, 0.0)  # noqa: E731
    taxi_past(board, ahead, range(20))
    picture = board.state()
    board.store.close()
    restarted = BoardService(EventStore(db_path), deck=deck, snapshot_every=7)
    assert restarted.state() == picture
    taxi_past(restarted, ahead, range(20, 30))
    assert [a for a, _, _ in alert_events(restarted)] == ["start"]
    mid = restarted.history(1.0)["danger"]
    assert [a["key"] for a in mid["alerts"]] == ["AC1/intake/P1"] and mid["people"] == ["P1"]
    assert restarted.history(0.2)["danger"]["alerts"] == []
    restarted.start_run()  # a new run: the old run's alert is ended in its own log
    assert restarted.alerts()["events"] == []
    old_run = restarted.runs()[0]["id"]
    assert [r for _, _, r in alert_events_of(restarted, old_run)] == [None, "run ended"]
    restarted.store.close()


def alert_events_of(service: BoardService, run: str) -> list[tuple[str, str, str | None]]:
    return [(e["action"], e["key"], e["reason"]) for e in service.alerts(run)["events"]]


def test_the_picture_draws_the_active_areas(service):
    taxi_past(service, lambda f, x, y: (x + 40.0, 20.0), range(20))
    areas = service.state()["danger"]["areas"]
    assert [(a["id"], a["kind"], a["alerted"]) for a in areas] == [
        ("AC1/exhaust", "exhaust", False),
        ("AC1/intake", "intake", False),
    ]
    x = 150.0 + 1.9
    intake = np.asarray(areas[1]["polygons"][0])
    expected = to_deck(RULES.aircraft["fa18"][0].polygons[0], x, 0.0, 0.0)
    assert intake == pytest.approx(expected, abs=0.005 + 1e-9)  # rounded to the centimetre


V3_EVENTS = old_log_schema(3, ("poses", "label", "markers", "correction"))


def test_a_log_from_before_alerts_takes_them(tmp_path, deck):
    """A schema-3 log (its CHECK names four event kinds) is rebuilt once and logs alerts after it."""
    path = tmp_path / "v3.sqlite3"
    with sqlite3.connect(path) as db:
        db.executescript(V3_EVENTS)
        db.execute("INSERT INTO runs (id, started_wall, registered_wall) VALUES ('old-run', 1.7e9, 1.7e9)")
        rows = [
            (
                f * 0.1,
                1.7e9 + f,
                "poses",
                json.dumps(record(f, f * 0.1, pose("AC1", 150.0 + f * 0.1, 0.0, 0.0))),
                1,
            )
            for f in range(10)
        ]
        db.executemany("INSERT INTO events (t, wall, kind, payload, run) VALUES (?, ?, ?, ?, ?)", rows)
    board = BoardService(EventStore(path), deck=deck)
    taxi_past(board, lambda f, x, y: body_to_deck(ahead_of_lip(2.0), x, y, 0.0), range(10, 15), "old-run")
    # the old rows' motion counts: P1 is alerted on the first new record, logged after it
    assert [(e["action"], e["seq"]) for e in board.alerts()["events"]] == [("start", 12)]
    board.store.close()


def test_every_aircraft_type_has_its_danger_areas():
    from patriot.assets import aircraft_classes

    assert set(RULES.aircraft) == set(aircraft_classes())
    for class_name, areas in RULES.aircraft.items():
        assert areas and all(len(p) >= 3 for a in areas for p in a.polygons), class_name
