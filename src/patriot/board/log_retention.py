"""Deleting old history from the event log (``patriot board --keep``): whole runs, or a run's poses
records up to a cut, so that what is kept still replays exactly.

A run cut at some record keeps its operator events (the labels, markers and corrections the
picture still shows, and their audit trail) and always its last poses record; the first record
kept is stored whole: a delta is re-encoded as a keyframe, a block cut in two keeps its later
records as a block of their own whose first member is the whole record. Cached snapshots at or
before the cut go.

Every function here runs with the store's lock held; :func:`cut_run` inside its transaction.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Callable
from typing import Any

from patriot.board.codec import BlockMember, decode_block, pack, record_text
from patriot.board.log_blocks import CODEC_BLOCK, CODEC_KEYFRAME, DELTA_CODECS, block_index_at, insert_block
from patriot.board.log_schema import in_transaction


def delete_runs(db: sqlite3.Connection, keys: list[int]) -> None:
    """Delete whole runs: their events, snapshots and registrations, in one transaction."""
    marks = ",".join("?" * len(keys))

    def delete() -> None:
        for table, column in (("events", "run"), ("snapshots", "run"), ("runs", "key")):
            db.execute(f"DELETE FROM {table} WHERE {column} IN ({marks})", keys)

    in_transaction(db, delete)


def cut_seq(db: sqlite3.Connection, run: int, cutoff_wall: float) -> int | None:
    """The seq of run ``run``'s last poses record received before ``cutoff_wall`` [Unix s], capped
    below its last record (None: nothing to cut)."""
    plain = db.execute(
        "SELECT MAX(seq) FROM events WHERE run = ? AND kind = 'poses' AND codec != ? AND wall < ?",
        (run, CODEC_BLOCK, cutoff_wall),
    ).fetchone()[0]
    block = db.execute(
        "SELECT MAX(seq) FROM events WHERE run = ? AND kind = 'poses' AND codec = ? AND wall < ?",
        (run, CODEC_BLOCK, cutoff_wall),
    ).fetchone()[0]
    inside = None
    if block is not None:
        index = block_index_at(db, block)
        inside = max(seq for seq, wall in zip(index.seqs, index.walls, strict=True) if wall < cutoff_wall)
    found = [seq for seq in (plain, inside) if seq is not None]
    if not found:
        return None
    first, last = db.execute(
        "SELECT MIN(seq), MAX(COALESCE(last_seq, seq)) FROM events WHERE run = ? AND kind = 'poses'",
        (run,),
    ).fetchone()
    cut = min(max(found), last - 1)
    return cut if cut >= first else None


def cut_run(db: sqlite3.Connection, run: int, cut: int, record_at: Callable[[int], dict[str, Any]]) -> int:
    """Delete run ``run``'s poses records with ``seq <= cut``, the first kept one made whole
    (``record_at(seq)``: the run's poses record at ``seq``, decoded); returns how many."""
    deleted = db.execute(
        "SELECT COALESCE(SUM(span), 0) FROM events WHERE run = ? AND kind = 'poses' AND COALESCE(last_seq, seq) <= ?",
        (run, cut),
    ).fetchone()[0]
    straddling = db.execute(  # the index alone finds it; its payload is read by seq
        "SELECT seq FROM events WHERE run = ? AND kind = 'poses' AND codec = ? AND seq <= ? AND last_seq > ?",
        (run, CODEC_BLOCK, cut, cut),
    ).fetchone()
    if straddling is not None:  # a block cut in two: its kept records, the first whole, a block
        (blob,) = db.execute("SELECT payload FROM events WHERE seq = ?", straddling).fetchone()
        decoded = decode_block(blob)
        kept = [(member, record) for member, record in decoded if member.seq > cut]
        first, record = kept[0]
        members = [BlockMember(first.seq, first.t, first.wall, record_text(record))]
        members += [member for member, _ in kept[1:]]
        db.execute("DELETE FROM events WHERE seq = ?", (straddling[0],))
        insert_block(db, run, members)
        deleted += len(decoded) - len(kept)
    else:
        head = db.execute(
            "SELECT seq, codec FROM events WHERE run = ? AND kind = 'poses' AND seq > ? ORDER BY seq LIMIT 1",
            (run, cut),
        ).fetchone()
        if head is not None and head[1] in DELTA_CODECS:  # made a keyframe
            db.execute(
                "UPDATE events SET codec = ?, payload = ? WHERE seq = ?",
                (CODEC_KEYFRAME, pack(record_at(head[0])), head[0]),
            )
    db.execute(
        "DELETE FROM events WHERE run = ? AND kind = 'poses' AND COALESCE(last_seq, seq) <= ?", (run, cut)
    )
    db.execute("DELETE FROM snapshots WHERE run = ? AND seq <= ?", (run, cut))
    return int(deleted)
