"""Fuzzed writes to the board: every POST of the write API answers 2xx, or 4xx with a JSON
``detail``; never a server error. Bodies are valid requests with one mutation, arbitrary JSON, or
arbitrary bytes; path parameters are arbitrary text."""

from __future__ import annotations

import itertools
import json
from collections.abc import Iterator
from urllib.parse import quote

import pytest
from fastapi.testclient import TestClient
from hypothesis import given
from hypothesis import strategies as st

from patriot.board.app import create_app
from patriot.board.service import BoardService
from patriot.board.store import EventStore
from tests.board.conftest import AUTH, TOKEN, pose, record
from tests.strategies import near_valid_or_arbitrary

RUN = "20250301T101500Z-fuzz01"
ASSETS = ("T1", "T2")

POSES = record(
    0,
    0.0,
    pose("T1", 250.0, 1.0, 30.0, state="confirmed", last_seen_t=0.0, wings="spread"),
    pose("T2", 230.0, -5.0, None, cls="person", role="yellow"),
) | {
    "capture_t": 1.7e9,
    "latency_s": 0.1,
    "processed_hz": 10.0,
    "cameras": [{"name": "pano_1", "age_s": 0.1, "stale": False}],
}

#: Route (with ``{asset}`` and ``{run}`` where the path takes them) → a valid body.
VALID_BODIES = {
    "/api/runs/{run}/poses": POSES,
    "/api/poses": POSES,
    "/api/runs": {"id": "20250301T101500Z-fuzz02", "started_wall": 1.7e9, "source": "fuzz"},
    "/api/assets/{asset}/label": {"side_number": "101", "squadron": "VFA-14"},
    "/api/assets/{asset}/markers": {"down": False, "fuel": "full", "launch_wave": 2, "chained": True},
    "/api/corrections/place": {"class": "tractor", "x": 240.0, "y": 3.0, "yaw_deg": 10.0, "operator": "lso"},
    "/api/corrections/move": {"id": "T1", "x": 251.0, "y": 1.5, "yaw_deg": 40.0, "run": RUN},
    "/api/corrections/remove": {"id": "T2"},
    "/api/corrections/merge": {"ids": ["T1", "T2"]},
    "/api/corrections/undo": {},
}

_later = itertools.count(1)


@pytest.fixture(scope="module")
def client(tmp_path_factory, deck) -> Iterator[TestClient]:
    """One board for the module, its run started and fed one record of :data:`ASSETS`."""
    service = BoardService(EventStore(tmp_path_factory.mktemp("board") / "board.sqlite3"), deck=deck)
    with TestClient(create_app(service, TOKEN)) as test_client:
        assert test_client.post("/api/runs", json={"id": RUN, "started_wall": 1.7e9}, headers=AUTH).is_success
        assert test_client.post(f"/api/runs/{RUN}/poses", json=POSES, headers=AUTH).is_success
        yield test_client
    service.store.close()


def fresh_times(body):
    """A poses body whose frame and t are the template's, moved after every record sent so far, so
    that mutated records are stored rather than refused as out of order."""
    if isinstance(body, dict) and body.get("t") == 0.0 and body.get("frame") == 0:
        n = next(_later)
        body = body | {"frame": n, "t": n * 0.1}
    return body


def assert_answered(reply) -> None:
    assert reply.status_code < 500, reply.text
    if reply.status_code >= 400:
        assert "detail" in reply.json(), reply.text
    else:
        reply.json()  # the success answers are JSON too (204 has no body)


ROUTE_BODIES = st.sampled_from(sorted(VALID_BODIES)).flatmap(
    lambda route: st.tuples(st.just(route), near_valid_or_arbitrary(VALID_BODIES[route]))
)
PATH_TEXT = st.sampled_from([RUN, "T1", "T2"]) | st.text(min_size=1, max_size=20)


@given(ROUTE_BODIES, PATH_TEXT)
def test_a_mutated_write_is_stored_or_refused_with_a_4xx(client, route_body, path_text):
    route, body = route_body
    path = route.format(run=quote(path_text if "{run}" in route and path_text[:1] == "x" else RUN, safe=""),
                        asset=quote(path_text, safe=""))  # fmt: skip
    reply = client.post(
        path, content=json.dumps(fresh_times(body)), headers=AUTH | {"Content-Type": "application/json"}
    )
    if reply.status_code == 204:
        return
    assert_answered(reply)


@given(
    st.sampled_from(sorted(VALID_BODIES)), st.binary(max_size=80) | st.sampled_from([b"[" * 100_000, b"\xff"])
)
def test_a_write_of_any_bytes_is_refused_with_a_4xx(client, route, data):
    path = route.format(run=RUN, asset="T1")
    reply = client.post(path, content=data, headers=AUTH | {"Content-Type": "application/json"})
    assert_answered(reply)


@given(PATH_TEXT)
def test_any_run_or_asset_in_the_path_is_answered(client, path_text):
    for route in ("/api/runs/{run}/poses", "/api/assets/{asset}/label"):
        path = route.format(run=quote(path_text, safe=""), asset=quote(path_text, safe=""))
        body = fresh_times(POSES) if "poses" in route else VALID_BODIES[route]
        assert_answered(client.post(path, json=body, headers=AUTH))
