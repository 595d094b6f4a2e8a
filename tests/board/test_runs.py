"""Feed runs: each run's history is its own, never rewritten; writers without runs keep working."""

from __future__ import annotations

import sqlite3
import time

import pytest

from patriot.board.log_records import UNREGISTERED, Event
from patriot.board.schemas import PosesIn
from patriot.board.service import BoardService
from patriot.board.state import BoardState, snapshot
from patriot.board.store import EventStore
from patriot.commands.board import parse_duration
from patriot.errors import PatriotError
from tests.board.conftest import AUTH, pose, record

RUN_A, RUN_B = "20250301T101500Z-aaaaaa", "20250301T111500Z-bbbbbb"


def _register(client, run_id: str, started: float = 1.74e9, source: str = "test") -> dict:
    reply = client.post(
        "/api/runs", json={"id": run_id, "started_wall": started, "source": source}, headers=AUTH
    )
    assert reply.status_code == 200, reply.text
    return reply.json()


def _post(client, run_id: str | None, body: dict):
    path = "/api/poses" if run_id is None else f"/api/runs/{run_id}/poses"
    return client.post(path, json=body, headers=AUTH)


def _reference(records: list[dict], t: float, deck) -> list[dict]:
    """The assets at board time t from one run's records alone, applied to an empty state."""
    state = BoardState()
    for seq, body in enumerate(records, start=1):
        if body["t"] <= t:
            state.apply(Event(seq, body["t"], 0.0, "poses", body))
    return snapshot(state, deck, (None, None), at_t=t)["assets"]


def test_two_runs_into_one_database_each_replay_their_own_history(client, deck):
    # run A: T1 taxis forward from t = 0 to 5; run B (the next feed, clock from 0 again): T9 parked
    a = [record(f, f * 0.5, pose("T1", 100 + 10 * f, 0, 0)) for f in range(11)]
    b = [record(f, f * 0.5, pose("T9", 250, -20 + f, 90), pose("T1", 40, 5)) for f in range(7)]
    _register(client, RUN_A)
    for body in a:
        assert _post(client, RUN_A, body).status_code == 200
    _register(client, RUN_B, started=1.74e9 + 3600)
    for body in b:
        assert _post(client, RUN_B, body).status_code == 200

    state = client.get("/api/state").json()
    assert state["run"] == RUN_B and (state["t_first"], state["t_last"]) == (0.0, 3.0)
    for t in (0.0, 1.2, 2.5, 3.0, 4.9, 5.0):
        for run_id, records in ((RUN_A, a), (RUN_B, b)):
            past = client.get(f"/api/history?t={t}&run={run_id}").json()
            assert past["run"] == run_id
            assert past["assets"] == _reference(_events(records), t, deck)
    assert client.get("/api/history?t=2.0").json() == client.get(f"/api/history?t=2.0&run={RUN_B}").json()
    runs = client.get("/api/runs").json()
    assert runs["current"] == RUN_B
    assert [(r["id"], r["records"], r["t_last"], r["current"]) for r in runs["runs"]] == [
        (RUN_A, 11, 5.0, False),
        (RUN_B, 7, 3.0, True),
    ]


def _events(records: list[dict]) -> list[dict]:
    """Records as the board logs them (validated, with the optional track fields filled in)."""
    return [PosesIn.model_validate(r).to_event() for r in records]


def test_a_record_older_than_its_runs_latest_is_409_and_changes_nothing(client):
    _register(client, RUN_A)
    assert _post(client, RUN_A, record(5, 0.5, pose("T1", 105, 0))).status_code == 200
    before = client.get("/api/state").json()
    late = _post(client, RUN_A, record(4, 0.4, pose("T1", 104, 0)))
    assert late.status_code == 409
    assert "older than run" in late.json()["detail"] and "append-only" in late.json()["detail"]
    assert client.get("/api/state").json() == before
    assert _post(client, RUN_A, record(5, 0.5, pose("T1", 106, 0))).status_code == 200  # same t: taken


def test_runs_are_registered_once_and_unknown_runs_are_404(client):
    first = _register(client, RUN_A, started=1.74e9)
    assert _register(client, RUN_A, started=1.74e9) == first  # a retried registration
    conflict = client.post("/api/runs", json={"id": RUN_A, "started_wall": 1.75e9}, headers=AUTH)
    assert conflict.status_code == 409 and "already registered" in conflict.json()["detail"]
    assert _post(client, "nope", record(0, 0.0)).status_code == 404
    assert client.get("/api/history?t=0&run=nope").status_code == 404
    assert client.post("/api/runs", json={"started_wall": 1.74e9}).status_code == 401
    made = client.post("/api/runs", json={"started_wall": 1.74e9, "source": "x"}, headers=AUTH).json()
    assert made["id"].startswith("20250219T") and made["current"] is True  # the board names it


def test_a_new_run_starts_with_an_empty_deck_and_its_own_labels(client):
    _register(client, RUN_A)
    _post(client, RUN_A, record(0, 0.0, pose("T1", 100, 0)))
    client.post("/api/assets/T1/label", json={"side_number": "101"}, headers=AUTH)
    _register(client, RUN_B)
    empty = client.get("/api/state").json()
    assert (empty["run"], empty["assets"], empty["frame"], empty["received_t"]) == (RUN_B, [], None, None)
    assert client.post("/api/assets/T1/label", json={"side_number": "1"}, headers=AUTH).status_code == 404
    _post(client, RUN_B, record(0, 0.0, pose("T1", 50, 0)))  # the next feed's T1 is another aircraft
    assert client.get("/api/state").json()["assets"][0]["side_number"] == ""
    assert client.get(f"/api/history?t=0&run={RUN_A}").json()["assets"][0]["side_number"] == "101"


def test_writers_without_runs_get_an_unregistered_run_each_time_they_start_again(client, service):
    for f in range(5):
        assert _post(client, None, record(f, f * 0.1, pose("T1", 100 + f, 0))).status_code == 200
    for f in range(3):  # the writer started again from t = 0: a new run, not a rewrite
        assert _post(client, None, record(f, f * 0.1, pose("T2", 200 + f, 0))).status_code == 200
    runs = client.get("/api/runs").json()["runs"]
    assert [(r["source"], r["records"]) for r in runs] == [(UNREGISTERED, 5), (UNREGISTERED, 3)]
    first = client.get(f"/api/history?t=0.2&run={runs[0]['id']}").json()["assets"]
    assert [(a["id"], a["x"]) for a in first] == [("T1", 102.0)]
    assert [(a["id"], a["x"]) for a in client.get("/api/state").json()["assets"]] == [("T2", 202.0)]


OLD_SCHEMA = """
CREATE TABLE events (seq INTEGER PRIMARY KEY AUTOINCREMENT, t REAL NOT NULL, wall REAL NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('poses', 'label', 'markers')), payload TEXT NOT NULL);
CREATE INDEX events_t ON events (t);
CREATE TABLE snapshots (seq INTEGER PRIMARY KEY, version INTEGER NOT NULL, state TEXT NOT NULL);
"""


def test_a_log_from_before_runs_is_split_where_time_goes_back(tmp_path, deck):
    """A database as the board wrote it before runs: two feeds, the second from t = 0 again."""
    import json

    path = tmp_path / "old.sqlite3"
    with sqlite3.connect(path) as db:
        db.executescript(OLD_SCHEMA)
        rows = [(f * 0.1, 1.7e9 + f, "poses", record(f, f * 0.1, pose("T1", 100 + f, 0))) for f in range(4)]
        rows.append((3 * 0.1, 1.7e9 + 4, "label", {"id": "T1", "side_number": "101"}))  # at the state's t
        rows += [(f * 0.1, 1.8e9 + f, "poses", record(f, f * 0.1, pose("T7", 7, f))) for f in range(2)]
        db.executemany(
            "INSERT INTO events (t, wall, kind, payload) VALUES (?, ?, ?, ?)",
            [(t, wall, kind, json.dumps(body)) for t, wall, kind, body in rows],
        )
        db.execute("INSERT INTO snapshots VALUES (2, 2, '{}')")
    board = BoardService(EventStore(path), deck=deck)
    first, second = board.runs()
    assert (first["records"], first["started_wall"], second["records"]) == (4, 1.7e9, 2)
    assert board.state()["run"] == second["id"] and board.state()["assets"][0]["id"] == "T7"
    old = board.history(0.35, first["id"])["assets"][0]
    assert (old["x"], old["side_number"]) == (103.0, "101")
    board.ingest_poses(record(2, 0.2, pose("T7", 7, 2)))  # an old writer carries on in its run
    assert board.runs()[1]["records"] == 3
    board.store.close()


def test_retention_deletes_whole_runs_older_than_the_cutoff_never_the_current(db_path, deck):
    store = EventStore(db_path)
    board = BoardService(store, deck=deck)
    for run_id in (RUN_A, RUN_B, "20250301T121500Z-cccccc"):
        board.start_run(run_id, started_wall=time.time())
        board.ingest_poses(record(0, 0.0, pose("T1", 100, 0)), run_id)
    cutoff = time.time()
    assert board.drop_runs_before(cutoff) == [RUN_A, RUN_B]  # the current run stays
    assert [r["id"] for r in board.runs()] == ["20250301T121500Z-cccccc"]
    assert [r.id for r in store.runs()] == ["20250301T121500Z-cccccc"] and len(store) == 1
    reopened = BoardService(EventStore(db_path), deck=deck)
    assert reopened.state() == board.state()
    store.close()
    reopened.store.close()


def test_keep_durations():
    assert parse_duration("7d") == 7 * 86400 and parse_duration("36h") == 36 * 3600
    assert parse_duration("1.5w") == 1.5 * 604800 and parse_duration("90s") == 90
    for bad in ("7", "0d", "-1d", "7 days", "d"):
        with pytest.raises(PatriotError, match="--keep"):
            parse_duration(bad)
