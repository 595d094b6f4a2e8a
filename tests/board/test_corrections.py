"""Operator corrections on the board (place, move, remove, merge, undo): what the picture shows,
the audit trail, and the refusals."""

from __future__ import annotations

import json
import sqlite3
import time

import pytest

from patriot.board.service import BoardService
from patriot.board.store import EventStore
from tests.board.conftest import AUTH, old_log_schema, pose, record

RUN = "20250301T101500Z-3fa2c1"


def start(client, run: str = RUN) -> None:
    assert client.post("/api/runs", json={"id": run, "started_wall": 1.7e9}, headers=AUTH).status_code == 200


def feed(client, frame: int, *assets: dict, run: str = RUN, **fields) -> dict:
    body = record(frame, frame * 0.2, *assets) | fields
    reply = client.post(f"/api/runs/{run}/poses", json=body, headers=AUTH)
    assert reply.status_code == 200, reply.text
    return reply.json()


def correct(client, action: str, body: dict, status: int = 200) -> dict:
    reply = client.post(f"/api/corrections/{action}", json=body, headers=AUTH)
    assert reply.status_code == status, reply.text
    return reply.json()


def shown(client) -> dict[str, dict]:
    return {a["id"]: a for a in client.get("/api/state").json()["assets"]}


AIRCRAFT = pose("T001", 250.0, 10.0, 90.0)
OTHER = pose("T002", 200.0, -5.0, 0.0)


@pytest.mark.parametrize("action", ["place", "move", "remove", "merge", "undo"])
def test_corrections_need_the_token_and_refusals_are_audited(client, service, action):
    start(client)
    feed(client, 0, AIRCRAFT)
    assert client.post(f"/api/corrections/{action}", json={"id": "T001"}).status_code == 401
    wrong = {"Authorization": "Bearer nope"}
    assert client.post(f"/api/corrections/{action}", json={"id": "T001"}, headers=wrong).status_code == 403
    refused = service.store.rejected_writes()
    route = f"POST /api/corrections/{action}"
    assert [(r.status, r.route) for r in refused] == [(401, route), (403, route)]
    assert client.get("/api/corrections").json()["corrections"] == []  # nothing was corrected


def test_a_move_shows_at_once_and_until_the_feed_answers_it(client):
    start(client)
    feed(client, 0, AIRCRAFT, OTHER)
    move = correct(client, "move", {"id": "T001", "x": 256.0, "y": 12.0, "yaw_deg": 100.0})
    moved = shown(client)["T001"]
    assert (moved["x"], moved["y"], moved["yaw_deg"], moved["corrected"]) == (256.0, 12.0, 100.0, "moved")
    assert moved["stale"] is False and shown(client)["T002"]["corrected"] is None
    # a feed that takes corrections: a record made before it took the move leaves the move shown ...
    feed(client, 1, AIRCRAFT, OTHER, corrections_seq=0)
    assert shown(client)["T001"]["x"] == 256.0
    # ... one made after it answers it: its pose stands
    feed(client, 2, pose("T001", 255.9, 12.1, 99.0), OTHER, corrections_seq=move["seq"])
    after = shown(client)["T001"]
    assert (after["x"], after["corrected"]) == (255.9, None)


def test_a_feed_that_takes_no_corrections_answers_a_move_with_its_next_record(client):
    start(client)
    feed(client, 0, AIRCRAFT)
    correct(client, "move", {"id": "T001", "x": 256.0, "y": 12.0})
    assert shown(client)["T001"]["yaw_deg"] == 90.0  # no heading given: the heading shown is kept
    feed(client, 1, AIRCRAFT)
    assert shown(client)["T001"]["x"] == 250.0


def test_a_placed_asset_shows_at_once_and_stays_until_the_feed_has_it(client):
    start(client)
    feed(client, 0, AIRCRAFT)
    placed = correct(
        client, "place", {"class": "e2", "x": 150.0, "y": -20.0, "yaw_deg": 45.0, "side_number": "600"}
    )
    assert placed["id"] == "OP1" and placed["before"] is None
    op1 = shown(client)["OP1"]
    assert (op1["class"], op1["x"], op1["y"], op1["yaw_deg"]) == ("e2", 150.0, -20.0, 45.0)
    assert (op1["side_number"], op1["corrected"], op1["stale"]) == ("600", "placed", False)
    feed(client, 1, AIRCRAFT)  # a feed that knows nothing of it: the operator's asset stays
    feed(client, 2, AIRCRAFT)
    assert shown(client)["OP1"]["corrected"] == "placed"
    # a feed that took it reports it under the same id, from its own cameras or the hold
    feed(client, 3, AIRCRAFT, pose("OP1", 150.2, -20.1, 44.0, "e2"), corrections_seq=placed["seq"])
    op1 = shown(client)["OP1"]
    assert (op1["x"], op1["corrected"], op1["side_number"]) == (150.2, None, "600")
    assert correct(client, "place", {"class": "tractor", "x": 160.0, "y": -20.0})["id"] == "OP2"


def test_a_removed_asset_stays_hidden_until_undone(client):
    start(client)
    feed(client, 0, AIRCRAFT, OTHER)
    removed = correct(client, "remove", {"id": "T002"})
    assert removed["before"]["x"] == 200.0 and removed["after"] is None
    feed(client, 1, AIRCRAFT, OTHER)  # the feed still reports it
    assert list(shown(client)) == ["T001"]
    assert client.get("/api/state").json()["derived"]["zones"] == client.get("/api/derived").json()["zones"]
    undo = correct(client, "undo", {})
    assert undo["undoes"] == removed["seq"] and list(shown(client)) == ["T001", "T002"]


def test_an_undone_removal_shows_the_asset_again_when_the_feed_dropped_it(client):
    """A feed that applies corrections deletes the removed track: the undo shows it at its last
    pose until the feed (which restores it) answers."""
    start(client)
    feed(client, 0, AIRCRAFT, OTHER)
    removed = correct(client, "remove", {"id": "T002"})
    feed(client, 1, AIRCRAFT, corrections_seq=removed["seq"])
    undo = correct(client, "undo", {"seq": removed["seq"]})
    back = shown(client)["T002"]
    assert (back["x"], back["corrected"]) == (200.0, "restored")
    feed(client, 2, AIRCRAFT, pose("T002", 200.1, -5.0, 0.0), corrections_seq=undo["seq"])
    assert (shown(client)["T002"]["x"], shown(client)["T002"]["corrected"]) == (200.1, None)


def test_merged_tracks_show_as_the_older_one_with_its_labels(client):
    start(client)
    feed(client, 0, AIRCRAFT)
    feed(client, 1, AIRCRAFT, pose("T003", 250.0, 16.0, 90.0))
    assert client.post("/api/assets/T003/label", json={"side_number": "101"}, headers=AUTH).status_code == 200
    merged = correct(client, "merge", {"ids": ["T003", "T001"], "operator": "ops 2"})
    assert (merged["id"], merged["merged_id"], merged["who"]) == ("T001", "T003", "ops 2")
    feed(client, 2, AIRCRAFT, pose("T003", 250.0, 16.0, 90.0))
    assets = shown(client)
    assert list(assets) == ["T001"] and assets["T001"]["side_number"] == "101"
    correct(client, "undo", {})
    assets = shown(client)
    assert list(assets) == ["T001", "T003"] and assets["T001"]["side_number"] == ""


def test_undo_the_last_or_a_given_one_and_what_cannot_be_undone(client):
    start(client)
    assert correct(client, "undo", {}, status=409)["detail"] == f"nothing to undo in run {RUN}"
    feed(client, 0, AIRCRAFT)
    first = correct(client, "move", {"id": "T001", "x": 252.0, "y": 10.0})
    second = correct(client, "place", {"class": "fa18", "x": 200.0, "y": 0.0})
    assert correct(client, "undo", {"seq": first["seq"]})["undoes"] == first["seq"]
    assert (shown(client)["T001"]["x"], shown(client)["T001"]["corrected"]) == (250.0, "moved")
    assert "OP1" in shown(client)
    detail = correct(client, "undo", {"seq": first["seq"]}, status=409)["detail"]
    assert detail.startswith(f"correction {first['seq']} was already undone")
    assert correct(client, "undo", {"seq": 999}, status=404)["detail"] == f"no correction 999 in run {RUN}"
    assert correct(client, "undo", {})["undoes"] == second["seq"]  # the newest one left
    assert "OP1" not in shown(client)
    correct(client, "undo", {}, status=409)


def test_the_audit_trail_keeps_who_when_before_and_after_per_run(client):
    start(client)
    feed(client, 0, AIRCRAFT)
    before = time.time()
    named = correct(
        client, "move", {"id": "T001", "x": 251.0, "y": 11.0, "yaw_deg": -170.0, "operator": "Lt Ruiz"}
    )
    anonymous = correct(client, "remove", {"id": "T001"})
    after = time.time()
    listed = client.get(f"/api/runs/{RUN}/corrections").json()
    assert listed["run"] == RUN and listed["last"] == anonymous["seq"]
    move, remove = listed["corrections"]
    assert move == named | {"undone_by": None}
    assert (move["action"], move["who"], move["id"]) == ("move", "Lt Ruiz", "T001")
    assert move["before"] == {"x": 250.0, "y": 10.0, "yaw_deg": 90.0}
    assert move["after"] == {"x": 251.0, "y": 11.0, "yaw_deg": -170.0}
    assert remove["who"] == "testclient:50000"  # no name given: the client's address
    assert remove["before"]["x"] == 251.0  # what the board showed: the moved pose
    assert before <= move["wall"] <= remove["wall"] <= after and move["t"] == 0.0
    assert [
        c["seq"] for c in client.get(f"/api/runs/{RUN}/corrections?after={move['seq']}").json()["corrections"]
    ] == [remove["seq"]]
    # the next run has its own corrections; the old run's stay listed under it
    start(client, "20250301T121500Z-bbbbbb")
    assert client.get("/api/corrections").json() == {
        "run": "20250301T121500Z-bbbbbb",
        "last": 0,
        "corrections": [],
    }
    assert len(client.get(f"/api/runs/{RUN}/corrections").json()["corrections"]) == 2
    assert feed(client, 0, AIRCRAFT, run="20250301T121500Z-bbbbbb")["corrections_seq"] == 0
    assert client.get("/api/runs/nope/corrections").status_code == 404


def test_a_record_reply_names_the_newest_correction(client):
    start(client)
    assert feed(client, 0, AIRCRAFT)["corrections_seq"] == 0
    move = correct(client, "move", {"id": "T001", "x": 251.0, "y": 10.0})
    assert feed(client, 1, AIRCRAFT)["corrections_seq"] == move["seq"]


@pytest.mark.parametrize(
    "action, body, status, detail",
    [
        ("move", {"id": "T404", "x": 250.0, "y": 10.0}, 404, "no asset 'T404' has been on the board in the current run"),
        ("move", {"id": "T001", "x": 400.0, "y": 10.0}, 422, "pose x=400 m, y=10 m is not on the flight deck"),
        ("place", {"class": "fa18", "x": 250.0, "y": 60.0}, 422, "pose x=250 m, y=60 m is not on the flight deck"),
        ("place", {"class": "fa18", "x": 250.0, "y": 0.0, "id": "T001"}, 409, "asset 'T001' has already been on the board in this run"),
        ("remove", {"id": "T001", "run": "20250301T121500Z-other0"}, 404, "no run '20250301T121500Z-other0' on this board: register it with POST /api/runs"),
    ],
)  # fmt: skip
def test_bad_corrections_are_one_line_refusals(client, action, body, status, detail):
    start(client)
    feed(client, 0, AIRCRAFT)
    assert correct(client, action, body, status=status) == {"detail": detail}
    assert client.get("/api/corrections").json()["corrections"] == []


@pytest.mark.parametrize(
    "action, body",
    [
        ("move", {"id": "T001", "x": "NaN", "y": 10.0}),
        ("move", {"id": "T001", "x": 250.0}),
        ("move", {"id": "T001", "x": 250.0, "y": 10.0, "heading": 3}),
        ("place", {"class": "zeppelin", "x": 250.0, "y": 0.0}),
        ("merge", {"ids": ["T001", "T001"]}),
        ("merge", {"ids": ["T001"]}),
        ("undo", {"seq": 0}),
        ("remove", {"id": "bad id"}),
    ],
)
def test_malformed_corrections_are_422(client, action, body):
    start(client)
    feed(client, 0, AIRCRAFT)
    content = json.dumps(body).replace('"NaN"', "NaN")
    reply = client.post(
        f"/api/corrections/{action}", content=content, headers=AUTH | {"Content-Type": "application/json"}
    )
    assert reply.status_code == 422, reply.text
    assert client.get("/api/corrections").json()["corrections"] == []


def test_conflicting_corrections_are_409(client):
    assert correct(client, "remove", {"id": "T001"}, status=409)["detail"] == "no run on the board to correct"
    start(client)
    feed(client, 0, AIRCRAFT, OTHER)
    removed = correct(client, "remove", {"id": "T002"})
    hidden = correct(client, "move", {"id": "T002", "x": 200.0, "y": 0.0}, status=409)["detail"]
    assert (
        hidden == f"asset 'T002' is hidden by correction {removed['seq']} (undo it to show the asset again)"
    )
    feed(client, 1, OTHER)  # T001 leaves the deck
    assert correct(client, "move", {"id": "T001", "x": 250.0, "y": 0.0}, status=409)["detail"] == (
        "asset 'T001' is not on the deck now"
    )
    start(client, "20250301T121500Z-bbbbbb")
    stale_page = correct(client, "place", {"class": "fa18", "x": 250.0, "y": 0.0, "run": RUN}, status=409)
    assert stale_page["detail"].startswith(f"run {RUN} is not the current run")


def test_corrections_survive_a_restart_and_replay_in_history(db_path, deck, client, service):
    start(client)
    feed(client, 0, AIRCRAFT, OTHER)
    feed(client, 1, AIRCRAFT, OTHER)
    correct(client, "remove", {"id": "T002"})
    correct(client, "move", {"id": "T001", "x": 240.0, "y": 0.0})
    feed(client, 2, AIRCRAFT, OTHER, corrections_seq=0)
    picture = client.get("/api/state").json()
    reopened = BoardService(EventStore(db_path), deck=deck)
    assert reopened.state() == picture
    assert [a["id"] for a in client.get("/api/history?t=0.1").json()["assets"]] == ["T001", "T002"]
    assert [(a["id"], a["x"]) for a in client.get("/api/history?t=0.4").json()["assets"]] == [("T001", 240.0)]
    reopened.store.close()


V2_EVENTS = old_log_schema(2, ("poses", "label", "markers"))


def test_a_log_from_before_corrections_takes_them_and_keeps_its_numbers(tmp_path, deck):
    path = tmp_path / "v2.sqlite3"
    with sqlite3.connect(path) as db:
        db.executescript(V2_EVENTS)
        db.execute("INSERT INTO runs (id, started_wall, registered_wall) VALUES (?, 1.7e9, 1.7e9)", (RUN,))
        rows = [(f * 0.2, 1.7e9 + f, "poses", json.dumps(record(f, f * 0.2, AIRCRAFT)), 1) for f in range(3)]
        db.executemany("INSERT INTO events (t, wall, kind, payload, run) VALUES (?, ?, ?, ?, ?)", rows)
        db.execute("DELETE FROM events WHERE seq = 3")  # a deleted number is never given again
    board = BoardService(EventStore(path), deck=deck)
    assert board.state()["assets"][0]["x"] == 250.0
    move = board.correct("move", _move_body(), "127.0.0.1:1")
    assert move["seq"] == 4
    board.store.close()
    reopened = BoardService(EventStore(path), deck=deck)
    assert reopened.state()["assets"][0]["x"] == 251.0
    reopened.store.close()


def _move_body():
    from patriot.board.schemas import MoveIn

    return MoveIn(id="T001", x=251.0, y=10.0)


def test_the_api_document_lists_each_correction_with_its_body(client):
    paths = client.get("/api/openapi.json").json()["paths"]
    listed = sorted(p.rsplit("/", 1)[1] for p in paths if p.startswith("/api/corrections/"))
    assert listed == ["merge", "move", "place", "remove", "undo"]
    place = paths["/api/corrections/place"]["post"]
    assert place["description"].startswith("Place an asset the feed does not show")
    body = place["requestBody"]["content"]["application/json"]["schema"]
    assert {"class", "x", "y"} <= set(body["properties"])
