"""The board's HTTP interface (SPEC 4a) through FastAPI's test client."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.board.conftest import AUTH, pose, record


def post(client, body, headers=AUTH, path="/api/poses"):
    return client.post(path, json=body, headers=headers)


def assets_by_id(client) -> dict[str, dict]:
    return {a["id"]: a for a in client.get("/api/state").json()["assets"]}


# -- authorisation ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "path, body",
    [
        ("/api/poses", record(0, 0.0, pose("T1", 100, 0))),
        ("/api/assets/T1/label", {"side_number": "101"}),
        ("/api/assets/T1/markers", {"down": True}),
        ("/api/auth", {}),
    ],
)
def test_writes_need_the_token(client, path, body):
    post(client, record(0, 0.0, pose("T1", 100, 0)))  # T1 exists, so only the token decides
    missing = client.post(path, json=body)
    assert missing.status_code == 401
    assert missing.headers["www-authenticate"] == "Bearer"
    assert client.post(path, json=body, headers={"Authorization": "Bearer nope"}).status_code == 403
    assert client.post(path, json=body, headers={"Authorization": "Basic dXNlcjpwYXNz"}).status_code == 401
    assert client.post(path, json=body, headers=AUTH).status_code in (200, 204)


def test_token_is_checked_before_the_body(client):
    """Garbage from someone without the token is an auth failure, not a parse report."""
    assert client.post("/api/poses", content=b"{not json").status_code == 401
    wrong = {"Authorization": "Bearer x"}
    assert client.post("/api/poses", content=b"{not json", headers=wrong).status_code == 403


def test_reading_is_open(client):
    for path in ("/", "/api/state", "/api/derived", "/api/deck", "/api/history?t=0", "/static/board.js"):
        assert client.get(path).status_code == 200, path


# -- malformed and oversized input ------------------------------------------------------------------


def one_asset(**fields) -> bytes:
    """A record whose one asset has ``fields`` replaced (raw JSON text: NaN and Infinity pass through)."""
    asset = {"id": '"A"', "class": '"fa18"', "x": "1", "y": "0", "yaw_deg": "0"} | fields
    members = ", ".join(f'"{k}": {v}' for k, v in asset.items() if v is not None)
    return b'{"frame": 0, "t": 0, "assets": [{' + members.encode() + b"}]}"


@pytest.mark.parametrize(
    "body, field",
    [
        (b"{not json", None),
        (b"[1, 2, 3]", None),
        (b'{"frame": 0, "t": 0}', "assets"),
        (b'{"frame": 0, "t": NaN, "assets": []}', "t"),
        (b'{"frame": -1, "t": 0, "assets": []}', "frame"),
        (one_asset(x='"far"'), "x"),
        (one_asset(x="1e9"), "x"),
        (one_asset(yaw_deg="Infinity"), "yaw_deg"),
        (one_asset(confidence="2"), "confidence"),
        (one_asset(id='"a/b"'), "id"),
        (one_asset(id=None), "id"),
    ],
)
def test_malformed_records_are_422_naming_the_field(client, body, field):
    reply = client.post("/api/poses", content=body, headers=AUTH | {"Content-Type": "application/json"})
    assert reply.status_code == 422
    problems = reply.json()["detail"]
    assert problems and all(p["loc"][0] == "body" for p in problems)
    if field is not None:
        assert any(field in p["loc"] for p in problems), problems
    assert client.get("/api/state").json()["seq"] == 0  # nothing logged


def test_duplicate_ids_in_one_record_are_rejected(client):
    reply = post(client, record(0, 0.0, pose("A", 1, 0), pose("A", 50, 0)))
    assert reply.status_code == 422 and "twice" in reply.json()["detail"][0]["msg"]


def test_oversized_body_is_413_and_the_board_keeps_working(client):
    big = record(0, 0.0, *[pose(f"T{i}", 100, 0, pad="x" * 2000) for i in range(600)])
    assert len(json.dumps(big)) > 1_000_000
    assert post(client, big).status_code == 413
    assert post(client, record(1, 0.1, pose("T1", 100, 0))).status_code == 200


def test_operator_inputs_forbid_unknown_fields_and_bad_values(client):
    post(client, record(0, 0.0, pose("T1", 100, 0)))
    for body in ({"engine_turnin": True}, {"fuel": "lots"}, {"launch_wave": 12}, {"down": "yes"}):
        assert post(client, body, path="/api/assets/T1/markers").status_code == 422, body
    for body in ({"side_number": "<script>"}, {"side_number": "123456789"}, {"colour": "red"}):
        assert post(client, body, path="/api/assets/T1/label").status_code == 422, body
    assert post(client, {"side_number": "1"}, path="/api/assets/NOPE/label").status_code == 404
    assert post(client, {"side_number": "1"}, path="/api/assets/a%20b/label").status_code == 422


def test_history_rejects_non_finite_time(client):
    assert client.get("/api/history?t=nan").status_code == 422
    assert client.get("/api/history?t=inf").status_code == 422
    assert client.get("/api/history").status_code == 422


# -- state, labels, markers, derived facts --------------------------------------------------------


def test_state_after_posts(client):
    person = pose("P1", 60, 2, None, "person")
    assert post(client, record(0, 0.0, pose("T1", 100, 5, 30), person)).json() == {
        "seq": 1,
        "corrections_seq": 0,
    }
    assert post(client, record(1, 0.1, pose("T1", 101, 5, 190), person)).json() == {
        "seq": 2,
        "corrections_seq": 0,
    }
    state = client.get("/api/state").json()
    assert state["t"] == pytest.approx(0.1) and state["frame"] == 1 and state["seq"] == 2
    assert (state["t_first"], state["t_last"]) == (0.0, pytest.approx(0.1))
    t1 = assets_by_id(client)["T1"]
    assert (t1["x"], t1["y"], t1["yaw_deg"], t1["class"]) == (101.0, 5.0, -170.0, "fa18")  # yaw wrapped
    assert t1["state"] == "confirmed" and t1["predicted"] is False and t1["stale"] is False
    assert assets_by_id(client)["P1"]["yaw_deg"] is None


def test_track_fields_from_the_tracker_are_kept(client):
    post(client, record(0, 0.0, pose("T1", 100, 5)))
    coasting = pose("T1", 102, 5, state="coasting", predicted=True, last_seen_t=0.0, age_s=3.0)
    post(client, record(5, 0.5, coasting))
    t1 = assets_by_id(client)["T1"]
    assert (t1["state"], t1["predicted"], t1["stale"], t1["last_seen_t"]) == ("coasting", True, True, 0.0)
    assert "age_s" not in t1  # unknown extras are ignored, not echoed


def test_a_fused_record_is_the_whole_picture(client):
    post(client, record(0, 0.0, pose("T1", 100, 5), pose("T2", 150, 5)))
    post(client, record(1, 0.1, pose("T1", 100, 5)))
    assert set(assets_by_id(client)) == {"T1"}
    post(client, record(2, 0.2, pose("C1", 90, 0), camera="pano_1"))  # per-camera: adds, removes nothing
    assert set(assets_by_id(client)) == {"T1", "C1"}


def test_labels_follow_the_track_id(client):
    post(client, record(0, 0.0, pose("T7", 100, 5)))
    label = {"side_number": "101", "squadron": "VFA-14"}
    assert post(client, label, path="/api/assets/T7/label").status_code == 200
    for frame in range(1, 6):
        post(client, record(frame, frame * 0.1, pose("T7", 100 + frame, 5 + frame, 10.0 * frame)))
    t7 = assets_by_id(client)["T7"]
    assert (t7["side_number"], t7["squadron"], t7["x"]) == ("101", "VFA-14", 105.0)
    post(client, {"squadron": "VFA-41"}, path="/api/assets/T7/label")  # partial: side number kept
    t7 = assets_by_id(client)["T7"]
    assert (t7["side_number"], t7["squadron"]) == ("101", "VFA-41")
    post(client, record(6, 0.6))  # the track leaves the deck ...
    assert "T7" not in assets_by_id(client)
    post(client, record(7, 0.7, pose("T7", 120, 0)))  # ... and comes back with its label
    assert assets_by_id(client)["T7"]["side_number"] == "101"


def test_markers_are_kept_and_updated_field_by_field(client):
    post(client, record(0, 0.0, pose("T1", 100, 5)))
    assert assets_by_id(client)["T1"]["markers"] == {
        "down": False, "fuel": "unknown", "ordnance": "none", "launch_wave": 0, "chained": False,
        "engine_turning": False,
    }  # fmt: skip
    post(client, {"down": True, "fuel": "low"}, path="/api/assets/T1/markers")
    post(client, {"launch_wave": 2, "chained": True}, path="/api/assets/T1/markers")
    post(client, record(1, 0.1, pose("T1", 103, 5)))
    post(client, {"fuel": "full"}, path="/api/assets/T1/markers")
    markers = assets_by_id(client)["T1"]["markers"]
    assert markers == {
        "down": True, "fuel": "full", "ordnance": "none", "launch_wave": 2, "chained": True,
        "engine_turning": False,
    }  # fmt: skip


def _inside(polygon, x, y):
    from matplotlib.path import Path

    return Path(np.asarray(polygon)).contains_point((x, y))


def test_asset_in_the_landing_area_fouls_the_deck(client, deck):
    landing = deck.raw["landing_area"]["polygon"]
    x, y = 120.0, 10.0
    assert _inside(landing, x, y)  # the reference: the deck file's own polygon
    post(client, record(0, 0.0, pose("T1", 280, -5)))
    derived = client.get("/api/derived").json()
    assert derived["foul_deck"] is False and derived["foul_assets"] == []
    post(client, record(1, 0.1, pose("T1", 280, -5), pose("P1", x, y, None, "person")))
    derived = client.get("/api/derived").json()
    assert derived["foul_deck"] is True and derived["foul_assets"] == ["P1"]
    assert "landing area" in assets_by_id(client)["P1"]["zones"]
    assert client.get("/api/state").json()["derived"] == derived


def test_catapult_and_elevator_occupancy(client, deck):
    cat1 = next(c for c in deck.raw["catapults"] if c["name"] == "cat1")
    on_cat = np.add(cat1["start"], np.subtract(cat1["end"], cat1["start"]) * 0.3)
    elevator2 = np.mean(next(e for e in deck.raw["elevators"] if e["name"] == "elevator2")["polygon"], axis=0)
    post(client, record(0, 0.0, pose("T1", *on_cat, 2.5), pose("T2", *elevator2, -90)))
    derived = client.get("/api/derived").json()
    assert derived["catapults"]["cat1"] == {"occupied": True, "assets": ["T1"]}
    assert derived["catapults"]["cat2"] == {"occupied": False, "assets": []}
    assert derived["elevators"]["elevator2"] == {"occupied": True, "assets": ["T2"]}
    assert not any(derived["elevators"][e]["occupied"] for e in ("elevator1", "elevator3", "elevator4"))
    for asset in client.get("/api/state").json()["assets"]:  # zones agree with the deck model's own test
        assert sorted(asset["zones"]) == sorted(deck.zones_at(asset["x"], asset["y"]))


def test_deck_and_classes_for_drawing(client, deck, fa18):
    assert client.get("/api/deck").json() == json.loads(json.dumps(deck.raw))
    post(client, record(0, 0.0, pose("T1", 100, 0), pose("E1", 90, 0, 0, "tow_tractor")))
    classes = client.get("/api/classes?names=person").json()
    assert classes["fa18"]["length"] == fa18.length and classes["fa18"]["span"] == fa18.span
    assert classes["fa18"]["category"] == "aircraft"
    assert classes["person"]["category"] == "person" and classes["tow_tractor"]["category"] == "equipment"


def test_the_page_is_served_with_a_strict_content_policy(client):
    page = client.get("/")
    assert "<svg" in page.text and "board.js" in page.text
    assert "default-src 'self'" in page.headers["content-security-policy"]
    assert "http" not in page.text.replace('xmlns="http://www.w3.org/2000/svg"', "")  # no CDN


def test_mutated_records_never_crash_the_board(client, rng):
    """Random field swaps with odd values: every reply is 200 or 422, and the state stays readable."""
    odd = [None, True, -1, 0, 1e308, -1e308, "", "x" * 300, [], {}, [1, 2], {"a": 1}, "NaN", 3.5, "T1"]
    fields = ["frame", "t", "camera", "assets", "id", "class", "x", "y", "yaw_deg", "confidence", "state",
              "predicted", "last_seen_t", "wings"]  # fmt: skip
    statuses = set()
    for _ in range(150):
        body = record(0, 0.0, pose("T1", 100, 0), pose("P1", 50, 5, None, "person"))
        for _ in range(int(rng.integers(1, 4))):
            field = fields[int(rng.integers(len(fields)))]
            value = odd[int(rng.integers(len(odd)))]
            assets = body["assets"]
            nested = field not in ("frame", "t", "camera", "assets") and isinstance(assets, list) and assets
            target = assets[int(rng.integers(len(assets)))] if nested else body
            if not isinstance(target, dict):
                continue
            target[field] = value
        reply = post(client, body)
        statuses.add(reply.status_code)
        assert reply.status_code in (200, 422), (body, reply.text)
    assert statuses == {200, 422}
    assert client.get("/api/state").status_code == 200
    assert client.get("/api/history?t=0").status_code == 200
