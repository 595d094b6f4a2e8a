"""Fault injection: SIGKILL a real `patriot board` in the middle of a burst of writes, start it
again on the same database: every acknowledged write is there, nothing half-written is."""

from __future__ import annotations

import contextlib
import sqlite3
import threading
import time

import httpx

from patriot.board.codec import KEYFRAME_EVERY
from patriot.board.log_blocks import CODEC_BLOCK
from patriot.board.schemas import PosesIn
from patriot.board.store import EventStore
from tests.board.conftest import TOKEN, BoardProcess, pose, record

WRITERS = 4
ACKS_BEFORE_KILL = 120  # ~30 per writer: well inside the burst, which has no end of its own
BURST_TIMEOUT_S = 90.0  # 120 commits of 70-asset records take seconds, on a loaded machine < 30 s
HEADERS = {"Authorization": f"Bearer {TOKEN}"}


def _deck_record(writer: int, frame: int) -> dict:
    """70 assets, a few moving: a record as big as a busy deck's."""
    assets = [
        pose(f"T{i:02d}", 20 + 4 * i + (frame * 0.37 if i < 5 else 0), -30 + i % 60, 1.5 * i)
        for i in range(70)
    ]
    return record(frame, frame * 0.1 + writer, *assets)


def _burst(url: str, run_id: str, writer: int, acked: list, sent: dict, stop: threading.Event) -> None:
    """Post records into one run as fast as the board takes them, until stopped or refused."""
    with httpx.Client(base_url=url, headers=HEADERS, timeout=10.0) as http:
        for frame in range(100_000):
            if stop.is_set():
                return
            body = _deck_record(writer, frame)
            sent[(run_id, frame)] = body
            try:
                reply = http.post(f"/api/runs/{run_id}/poses", json=body)
            except httpx.TransportError:
                return  # the board is gone: this write is unacknowledged
            if reply.status_code != 200:
                return
            acked.append((run_id, frame, reply.json()["seq"]))


def test_acknowledged_writes_survive_sigkill_mid_burst(tmp_path, deck):
    db = tmp_path / "board.sqlite3"
    board = BoardProcess(db)
    runs = [f"20250301T1000{w:02d}Z-crash{w}" for w in range(WRITERS)]
    for run_id in runs:
        reply = httpx.post(
            f"{board.url}/api/runs", json={"id": run_id, "started_wall": 1.74e9}, headers=HEADERS
        )
        assert reply.status_code == 200, reply.text
    acked: list[tuple[str, int, int]] = []
    sent: dict[tuple[str, int], dict] = {}
    stop = threading.Event()
    writers = [
        threading.Thread(target=_burst, args=(board.url, run_id, w, acked, sent, stop), daemon=True)
        for w, run_id in enumerate(runs)
    ]
    for writer in writers:
        writer.start()
    deadline = time.monotonic() + BURST_TIMEOUT_S
    while (
        len(acked) < ACKS_BEFORE_KILL and time.monotonic() < deadline and any(w.is_alive() for w in writers)
    ):
        time.sleep(0.005)
    board.kill()  # SIGKILL while the writers' requests are in flight
    stop.set()
    for writer in writers:
        writer.join(timeout=15)
    assert not any(w.is_alive() for w in writers), "a writer did not notice the board had gone"
    assert len(acked) >= ACKS_BEFORE_KILL, f"only {len(acked)} writes acknowledged in {BURST_TIMEOUT_S} s"
    acknowledged = list(acked)

    restarted = BoardProcess(db)
    try:
        listed = {r["id"]: r for r in httpx.get(f"{restarted.url}/api/runs").json()["runs"]}
        for run_id in runs:
            frames = [frame for r, frame, _ in acknowledged if r == run_id]
            assert listed[run_id]["records"] >= len(frames)
            if frames:  # the run's picture at its last acknowledged record is that record
                body = sent[(run_id, max(frames))]
                past = httpx.get(
                    f"{restarted.url}/api/history", params={"t": body["t"], "run": run_id}
                ).json()
                assert [(a["id"], a["x"], a["y"]) for a in past["assets"]] == [
                    (a["id"], a["x"], a["y"]) for a in body["assets"]
                ]
        # a writer carries on after the restart: the run's stored tail decodes and takes the next one
        run_id = runs[0]
        after = listed[run_id]["records"]
        reply = httpx.post(
            f"{restarted.url}/api/runs/{run_id}/poses", json=_deck_record(0, after + 5), headers=HEADERS
        )
        assert reply.status_code == 200, reply.text
    finally:
        restarted.kill()

    assert sqlite3.connect(db).execute("PRAGMA integrity_check").fetchone() == ("ok",)
    store = EventStore(db)
    stored = {}
    for event in store.events():
        run_id = next(r.id for r in store.runs() if r.key == event.run)
        stored[(run_id, event.payload["frame"])] = (event.seq, event.payload)
    store.close()
    for run_id, frame, seq in acknowledged:  # every acknowledged write, at its sequence number
        assert stored[(run_id, frame)][0] == seq
    for (run_id, frame), (_, payload) in stored.items():  # everything stored is a whole sent record
        body = sent.get((run_id, frame)) or _deck_record(0, frame)
        assert payload == PosesIn.model_validate(body).to_event()
    for run_id in runs:  # and no run has a hole: its frames are 0..n-1 (plus the one posted after)
        frames = sorted(frame for r, frame in stored if r == run_id)
        expected = list(range(len(frames) - (run_id == runs[0])))
        assert frames[: len(expected)] == expected


def test_sigkill_while_a_keyframe_post_folds_the_hundred_before_it(tmp_path, deck):
    """The post that makes a run's third keyframe also folds the hundred records before it into a
    block, in one transaction: SIGKILL it in flight and every acknowledged record is still there,
    decoded exactly, at its seq, whether the fold was committed or not."""
    db = tmp_path / "board.sqlite3"
    board = BoardProcess(db)
    run_id = "20250301T100000Z-folded"
    sent, acked = {}, {}
    with httpx.Client(base_url=board.url, headers=HEADERS, timeout=30.0) as http:
        assert http.post("/api/runs", json={"id": run_id, "started_wall": 1.74e9}).status_code == 200
        for frame in range(2 * KEYFRAME_EVERY):
            sent[frame] = _deck_record(0, frame)
            acked[frame] = http.post(f"/api/runs/{run_id}/poses", json=sent[frame]).json()["seq"]
    sent[2 * KEYFRAME_EVERY] = _deck_record(0, 2 * KEYFRAME_EVERY)
    in_flight = threading.Thread(
        target=lambda: _post_quietly(board.url, run_id, sent[2 * KEYFRAME_EVERY]), daemon=True
    )
    in_flight.start()
    time.sleep(0.005)  # the request on its way: the kill lands before, during or after the fold
    board.kill()
    in_flight.join(timeout=15)

    assert sqlite3.connect(db).execute("PRAGMA integrity_check").fetchone() == ("ok",)
    store = EventStore(db)
    stored = {e.payload["frame"]: (e.seq, e.payload) for e in store.events() if e.kind == "poses"}
    codecs = {row[0] for row in store._db.execute("SELECT codec FROM events WHERE kind = 'poses'")}
    store.close()
    assert set(stored) - set(acked) <= {2 * KEYFRAME_EVERY}  # at most the post in flight
    for frame, seq in acked.items():
        assert stored[frame] == (seq, PosesIn.model_validate(sent[frame]).to_event())
    assert CODEC_BLOCK in codecs  # the first hundred was folded when the second keyframe came


def _post_quietly(url: str, run_id: str, body: dict) -> None:
    """Post one record; the board killed meanwhile leaves the write unacknowledged."""
    with contextlib.suppress(httpx.TransportError):
        httpx.post(f"{url}/api/runs/{run_id}/poses", json=body, headers=HEADERS, timeout=10.0)
