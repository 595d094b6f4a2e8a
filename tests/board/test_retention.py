"""Retention (`patriot board --keep`): runs are cut at record time, what is kept replays exactly,
refused writes age out of the audit table with the rest."""

from __future__ import annotations

import threading
import time

from patriot.board.codec import KEYFRAME_EVERY
from patriot.board.log_blocks import CODEC_BLOCK, CODEC_KEYFRAME
from patriot.board.schemas import LabelIn, PosesIn
from patriot.board.service import BoardService
from patriot.board.store import EventStore
from patriot.commands.board import retain_until_stopped
from tests.board.conftest import pose, record

WALL0 = 1.75e9  # receive time [Unix s] of a run's first record; one record every 0.1 s after


def _moving(frame: int) -> dict:
    """A fused record of three assets, two of them moving every frame (so every delta has steps)."""
    return record(
        frame,
        round(frame * 0.1, 6),
        pose("T1", round(100 + frame * 0.0137, 4), 2.5, round(frame * 0.3 % 360 - 180, 4)),
        pose("T2", 200.0, round(-10 + frame * 0.021, 4), 90.0),
        pose("T3", 150.0, 0.0, None, cls="person"),
    )


def _feed(store: EventStore, run: int, frames: range) -> dict[int, dict]:
    """Append ``frames`` to ``run`` at known receive times, a label now and then; seq → record."""
    logged = {}
    for frame in frames:
        body = _moving(frame)
        logged[store.append("poses", body, t=body["t"], wall=WALL0 + frame * 0.1, run=run)] = body
        if frame % 60 == 5:
            label = {"id": "T1", "side_number": str(frame)}
            store.append("label", label, t=body["t"], wall=WALL0 + frame * 0.1, run=run)
    return logged


def _pictures(board: BoardService, times: list[float]) -> list[tuple]:
    """What a history query shows at each time: frame, and each asset's pose and side number."""
    shown = []
    for t in times:
        past = board.history(t)
        shown.append(
            (
                past["frame"],
                [(a["id"], a["x"], a["y"], a["yaw_deg"], a["side_number"]) for a in past["assets"]],
            )
        )
    return shown


def test_keep_cuts_a_run_inside_and_the_kept_part_replays_exactly(db_path, deck):
    store = EventStore(db_path)
    old = store.add_run("20250301T090000Z-aaaaaa", started_wall=WALL0 - 900).key
    store.append("poses", _moving(0), t=0.0, wall=WALL0 - 900, run=old)  # long finished
    current = store.add_run("20250301T100000Z-bbbbbb", started_wall=WALL0).key
    frames = 3 * KEYFRAME_EVERY + 40
    logged = _feed(store, current, range(frames))
    board = BoardService(store, deck=deck, snapshot_every=70)
    cut_frame = KEYFRAME_EVERY + 37  # inside the second block
    kept_times = [cut_frame * 0.1 + dt for dt in (0.0, 0.05, 4.2, 12.34, 25.0)] + [frames * 0.1]
    before = _pictures(board, kept_times)
    live = board.state()
    shown_frames = [max(b["frame"] for b in logged.values() if b["t"] <= t) for t in kept_times]
    assert [frame for frame, _ in before] == shown_frames  # history inside blocks finds its record

    deleted = board.retain(WALL0 + cut_frame * 0.1 - 0.05)  # records from cut_frame on stay

    assert deleted.runs == ["20250301T090000Z-aaaaaa"] and deleted.records == cut_frame
    kept = [e for e in store.events(current) if e.kind == "poses"]
    assert [e.payload["frame"] for e in kept] == list(range(cut_frame, frames))
    assert all(e.payload == logged[e.seq] and e.wall == WALL0 + e.payload["frame"] * 0.1 for e in kept)
    labels = [e.payload["side_number"] for e in store.events(current) if e.kind == "label"]
    assert labels == [str(f) for f in range(frames) if f % 60 == 5]  # operator events stay
    first_row = store._db.execute(
        "SELECT codec, span FROM events WHERE run = ? AND kind = 'poses' ORDER BY seq LIMIT 1", (current,)
    ).fetchone()
    assert first_row == (CODEC_BLOCK, 2 * KEYFRAME_EVERY - cut_frame)  # the cut block's later records
    assert board.runs()[0]["records"] == frames - cut_frame
    assert _pictures(board, kept_times) == before
    assert board.state()["assets"] == live["assets"]

    restarted = BoardService(EventStore(db_path), deck=deck, snapshot_every=70)  # replays the kept part
    assert restarted.state()["assets"] == live["assets"] and _pictures(restarted, kept_times) == before
    later = PosesIn.model_validate(_moving(frames)).to_event()  # the writer carries on after a restart
    seq = restarted.ingest_poses(later, "20250301T100000Z-bbbbbb")
    assert next(iter(restarted.store.events(current, after_seq=seq - 1))).payload == later
    restarted.store.close()
    store.close()


def test_a_cut_inside_the_open_hundred_makes_its_first_kept_record_whole(db_path, deck):
    store = EventStore(db_path)
    run = store.add_run("20250301T100000Z-cccccc", started_wall=WALL0).key
    frames = 2 * KEYFRAME_EVERY + 60
    logged = _feed(store, run, range(frames))
    board = BoardService(store, deck=deck)
    cut_frame = 2 * KEYFRAME_EVERY + 23  # inside the keyframe interval not yet folded
    kept_times = [cut_frame * 0.1 + dt for dt in (0.0, 1.55, 3.6)]
    before = _pictures(board, kept_times)

    assert board.retain(WALL0 + cut_frame * 0.1 - 0.05).records == cut_frame

    rows = store._db.execute(
        "SELECT codec FROM events WHERE run = ? AND kind = 'poses' ORDER BY seq", (run,)
    ).fetchall()
    assert rows[0] == (CODEC_KEYFRAME,) and len(rows) == frames - cut_frame
    kept = [e for e in store.events(run) if e.kind == "poses"]
    assert [e.payload for e in kept] == [logged[s] for s in sorted(logged) if logged[s]["frame"] >= cut_frame]
    assert _pictures(board, kept_times) == before
    for frame in range(frames, frames + KEYFRAME_EVERY + 5):  # on through the next fold
        board.ingest_poses(_moving(frame), "20250301T100000Z-cccccc")
    replayed = [e.payload["frame"] for e in store.events(run) if e.kind == "poses"]
    assert replayed == list(range(cut_frame, frames + KEYFRAME_EVERY + 5))
    spans = store._db.execute("SELECT span FROM events WHERE codec = ?", (CODEC_BLOCK,)).fetchall()
    assert spans == [(KEYFRAME_EVERY,)]  # the first kept record and the 99 after it, folded
    store.close()


def test_a_run_with_nothing_newer_than_the_cutoff_keeps_its_last_record(db_path, deck):
    """The current run fed long ago: its picture stays (its last record), the rest goes."""
    store = EventStore(db_path)
    run = store.add_run("20250301T100000Z-dddddd", started_wall=WALL0).key
    _feed(store, run, range(KEYFRAME_EVERY + 30))
    board = BoardService(store, deck=deck)
    board.set_label("T2", LabelIn(side_number="202"))
    live = board.state()
    assert board.retain(time.time()).records == KEYFRAME_EVERY + 29
    assert [e.payload["frame"] for e in store.events(run) if e.kind == "poses"] == [KEYFRAME_EVERY + 29]
    assert BoardService(store, deck=deck).state()["assets"] == live["assets"]
    store.close()


def test_keep_deletes_refused_writes_older_than_the_duration(db_path, deck):
    store = EventStore(db_path)
    board = BoardService(store, deck=deck)
    keep_s = 3600.0
    now = time.time()
    for age_s, route in (
        (2 * keep_s, "POST /api/poses"),
        (keep_s + 60, "POST /api/runs"),
        (60, "POST /api/auth"),
    ):
        store.log_rejected(403, "127.0.0.1:5000", route, "wrong token", wall=now - age_s)
    stop = threading.Event()
    stop.set()  # one retention pass, as `patriot board --keep 1h` makes at start
    retain_until_stopped(board, keep_s, stop)
    assert [row.route for row in store.rejected_writes()] == ["POST /api/auth"]
    store.close()
