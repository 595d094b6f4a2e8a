"""The WebSocket push: the current picture at once, then every change, to every open page."""

from __future__ import annotations

import threading

from patriot.board.replay import replay_poses
from tests.board.conftest import AUTH, pose, receive_json, record


def test_new_viewer_gets_the_current_picture_at_once(client):
    client.post("/api/poses", json=record(0, 0.0, pose("T1", 120, -10, 90)), headers=AUTH)
    with client.websocket_connect("/ws") as ws:
        message = receive_json(ws)
    assert message["type"] == "state"
    assert message["state"] == client.get("/api/state").json()
    assert message["state"]["assets"][0]["x"] == 120.0


def test_every_change_is_pushed_to_every_viewer(client):
    client.post("/api/poses", json=record(0, 0.0, pose("T1", 100, 0)), headers=AUTH)
    with client.websocket_connect("/ws") as first, client.websocket_connect("/ws") as second:
        assert receive_json(first)["state"]["seq"] == receive_json(second)["state"]["seq"] == 1
        client.post("/api/poses", json=record(1, 0.1, pose("T1", 101, 0)), headers=AUTH)
        for ws in (first, second):
            state = receive_json(ws)["state"]
            assert (state["seq"], state["assets"][0]["x"]) == (2, 101.0)
        client.post("/api/assets/T1/label", json={"side_number": "300"}, headers=AUTH)
        for ws in (first, second):
            state = receive_json(ws)["state"]
            assert (state["seq"], state["assets"][0]["side_number"]) == (3, "300")


def test_rejected_writes_push_nothing(client):
    with client.websocket_connect("/ws") as ws:
        assert receive_json(ws)["state"]["seq"] == 0
        assert client.post("/api/poses", json={"frame": 0}, headers=AUTH).status_code == 422
        assert client.post("/api/poses", json=record(0, 0.0, pose("T1", 1, 0))).status_code == 401
        client.post("/api/poses", json=record(0, 0.0, pose("T1", 1, 0)), headers=AUTH)
        assert receive_json(ws)["state"]["seq"] == 1  # the next message is the accepted write


def test_pushes_from_another_thread_arrive(client, service):
    """An in-process replay (as `patriot demo` runs it) feeds the board from a worker thread."""
    records = [record(i, i * 0.1, pose("T1", 100 + i, 0)) for i in range(20)]
    with client.websocket_connect("/ws") as ws:
        receive_json(ws)
        feeder = threading.Thread(target=replay_poses, args=(service, records), kwargs={"speed": None})
        feeder.start()
        feeder.join(timeout=30)
        assert not feeder.is_alive(), "the replay thread did not finish 20 records within 30 s"
        # a slow page may skip intermediate pictures, never the last one; the replay's run starts
        # with an empty picture (seq 0), then seq rises with every write: at most 21 pictures
        seen = [receive_json(ws)["state"]["seq"]]
        while seen[-1] < 20 and len(seen) < 21:
            seen.append(receive_json(ws)["state"]["seq"])
        assert seen[-1] == 20, f"pictures pushed up to seq {seen}, never the last write's 20"
        assert seen == sorted(set(seen)), f"pictures out of order or repeated: {seen}"
    assert client.get("/api/state").json()["assets"][0]["x"] == 119.0
