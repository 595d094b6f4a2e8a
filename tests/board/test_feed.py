"""The live feed on the board: records from `patriot live` carry capture times and the cameras'
health; the board stamps when each arrived and shows rate, glass-to-board latency and stale cameras."""

from __future__ import annotations

import time

from tests.board.conftest import AUTH, pose, record


def live_record(
    frame: int,
    t: float,
    capture_t: float | None,
    stale: tuple[str, ...] = (),
    cameras: tuple[str, ...] = ("pano_1", "fixed_aft"),
    processed_hz: float = 1.5,
    asset: dict | None = None,
) -> dict:
    """A record as `patriot live` writes it: one asset, the live fields, each camera's health."""
    body = record(frame, t, asset or pose("T1", 100, 0))
    body.update(
        capture_t=capture_t,
        latency_s=None if capture_t is None else 0.4,
        processed_hz=processed_hz,
        cameras=[
            {
                "name": name,
                "stale": name in stale,
                "age_s": 2.5 if name in stale else 0.1,
                "in_step": name not in stale,
            }
            for name in cameras
        ],
    )
    return body


def test_a_live_record_gives_the_feed_with_its_glass_to_board_latency(client):
    captured = time.time() - 0.3
    before = time.time()
    assert client.post("/api/poses", json=live_record(0, 0.0, captured), headers=AUTH).status_code == 200
    after = time.time()
    feed = client.get("/api/state").json()["feed"]
    # the board stamps the arrival between the post's start and its reply
    assert before <= feed["received_t"] <= after
    assert feed["glass_to_board_s"] == feed["received_t"] - captured
    assert 0.3 <= feed["glass_to_board_s"] <= 0.3 + (after - before)
    assert feed["latency_s"] == 0.4 and feed["processed_hz"] == 1.5
    assert feed["stale_cameras"] == []


def test_stale_cameras_and_a_heartbeat_are_shown(client):
    client.post("/api/poses", json=live_record(0, 0.0, time.time()), headers=AUTH)
    client.post("/api/poses", json=live_record(0, 0.5, None, stale=("fixed_aft",)), headers=AUTH)
    feed = client.get("/api/state").json()["feed"]
    assert feed["stale_cameras"] == ["fixed_aft"]
    assert feed["capture_t"] is None and feed["glass_to_board_s"] is None
    assert [c["name"] for c in feed["cameras"]] == ["pano_1", "fixed_aft"]


def test_records_without_live_fields_leave_no_feed(client):
    client.post("/api/poses", json=record(0, 0.0, pose("T1", 100, 0)), headers=AUTH)
    assert client.get("/api/state").json()["feed"] is None


def test_malformed_live_fields_are_rejected(client):
    bad = live_record(0, 0.0, time.time())
    bad["cameras"][0]["stale"] = "yes"
    assert client.post("/api/poses", json=bad, headers=AUTH).status_code == 422
    negative = live_record(0, 0.0, time.time())
    negative["latency_s"] = -1.0
    assert client.post("/api/poses", json=negative, headers=AUTH).status_code == 422


def test_history_shows_the_feed_as_it_was(client):
    client.post("/api/poses", json=live_record(0, 0.0, time.time()), headers=AUTH)
    client.post("/api/poses", json=live_record(1, 1.0, None, stale=("pano_1",)), headers=AUTH)
    assert client.get("/api/history?t=0.5").json()["feed"]["stale_cameras"] == []
    assert client.get("/api/history?t=1.0").json()["feed"]["stale_cameras"] == ["pano_1"]
