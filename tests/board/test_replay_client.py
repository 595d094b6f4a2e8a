"""Replaying poses files into a board, and the HTTP client `patriot track --board` uses."""

from __future__ import annotations

import json
import socket
import threading
import time

import httpx
import pytest

from patriot.board.client import BoardClient
from patriot.board.replay import load_poses_file, replay_poses
from patriot.board.store import EventStore
from patriot.errors import PatriotError
from tests.board.conftest import TOKEN, pose, record


def test_replay_keeps_the_pace(service):
    records = [record(i, i * 0.05, pose("T1", 100 + i, 0)) for i in range(9)]  # 0.4 s of poses
    start = time.monotonic()
    assert replay_poses(service, records, speed=2.0) == 9
    elapsed = time.monotonic() - start
    assert 0.2 <= elapsed < 1.5
    assert service.state()["assets"][0]["x"] == 108.0 and service.state()["t"] == pytest.approx(0.4)


def test_looping_replay_moves_time_forward_until_stopped(service):
    records = [record(i, 10.0 + i * 0.1, pose("T1", 100 + i, 0)) for i in range(5)]
    stop = threading.Event()
    feeder = threading.Thread(target=replay_poses, args=(service, records, 50.0, True, stop))
    feeder.start()
    deadline = time.monotonic() + 10
    while len(service.store) < 12 and time.monotonic() < deadline:
        time.sleep(0.01)
    stop.set()
    feeder.join(timeout=5)
    assert not feeder.is_alive()
    events = list(service.store.events())
    times = [e.t for e in events]
    frames = [e.payload["frame"] for e in events]
    assert len(events) >= 12
    assert times == sorted(times) and len(set(times)) == len(times)  # strictly increasing across laps
    assert frames[5] == 5 and times[5] == pytest.approx(10.5)  # lap 2 starts one step after lap 1 ends


def test_replay_into_a_bare_store(db_path):
    store = EventStore(db_path)
    replay_poses(store, [record(0, 0.0, pose("T1", 1, 2))], speed=None)
    assert [e.kind for e in store.events()] == ["poses"]
    store.close()


def test_a_bad_poses_file_names_the_line(tmp_path):
    path = tmp_path / "poses.jsonl"
    lines = [record(0, 0.0, pose("T1", 1, 0)), record(1, 0.1, pose("T1", "left", 0))]
    path.write_text("\n".join(json.dumps(line) for line in lines) + "\n")
    with pytest.raises(PatriotError, match=r"poses.jsonl: line 2: assets\.0\.x: "):
        load_poses_file(path)
    with pytest.raises(PatriotError, match="speed must be > 0"):
        replay_poses(EventStore(":memory:"), lines[:1], speed=0.0)


def test_client_posts_to_a_live_board(board_process):
    with BoardClient(board_process.url + "/", TOKEN) as board:
        board.post_poses(record(0, 0.0, pose("T1", 120, -10, 90)))
        board.set_label("T1", side_number="101")
        state = board.state()
    assert state["assets"][0]["x"] == 120.0 and state["assets"][0]["side_number"] == "101"


def test_client_errors_are_one_line(board_process):
    with pytest.raises(PatriotError, match=r"token rejected \(HTTP 403\)"):
        BoardClient(board_process.url, "wrong").post_poses(record(0, 0.0))
    with pytest.raises(PatriotError, match=r"/api/poses: HTTP 422: assets\.0\.x: "):
        BoardClient(board_process.url, TOKEN).post_poses(record(0, 0.0, pose("T1", "far", 0)))
    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with pytest.raises(PatriotError, match=rf"board http://127.0.0.1:{port}: unreachable"):
        BoardClient(f"http://127.0.0.1:{port}", TOKEN, timeout_s=2).post_poses(record(0, 0.0))
    with pytest.raises(PatriotError, match="must start with http"):
        BoardClient("127.0.0.1:8000", TOKEN)
    with pytest.raises(PatriotError, match="token is needed"):
        BoardClient("http://127.0.0.1:8000", "")


def test_a_feed_posts_into_a_run_of_its_own(board_process):
    """Two feeds, as two `patriot track --board` runs would be: each registered, each its own history."""
    ids = []
    for x in (120.0, 60.0):
        with BoardClient(board_process.url, TOKEN) as feed:
            ids.append(feed.start_run("patriot track", started_wall=1.74e9 + x))
            feed.post_poses(record(0, 0.0, pose("T1", x, -10, 90)))
            feed.post_poses(record(1, 0.5, pose("T1", x + 1, -10, 90)))
            with pytest.raises(PatriotError, match=r"HTTP 409: record t=0.2 s is older than run"):
                feed.post_poses(record(2, 0.2, pose("T1", x + 2, -10, 90)))
    listed = {r["id"]: r for r in httpx.get(f"{board_process.url}/api/runs").json()["runs"]}
    assert [(listed[i]["source"], listed[i]["records"], listed[i]["started_wall"]) for i in ids] == [
        ("patriot track", 2, 1.74e9 + 120.0),
        ("patriot track", 2, 1.74e9 + 60.0),
    ]
    assert ids[0] != ids[1] and listed[ids[1]]["current"]
