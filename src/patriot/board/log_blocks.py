"""How a row of the event log's ``events`` table holds its event: the row's ``codec``, the folding
of a finished run of poses records into one *block* row, and each row decoded back into events.

Poses records are stored compactly (:mod:`patriot.board.codec`): every
:data:`~patriot.board.codec.KEYFRAME_EVERY`-th record of a run whole (zlib of its JSON), the others
as what changed since the run's previous record. When a run's next keyframe is written, the
finished interval (its keyframe and the deltas after it) is folded into one block row in the same
transaction: the row takes the interval's first ``seq`` and ``t``, ``span`` says how many records
it holds, ``last_seq`` and ``last_t`` are its last record's. A crash leaves either the rows or the
block, never part of either. Operator events are stored as JSON text.

Every function here that takes the connection runs with the store's lock held; those that write
run inside its transaction.
"""

from __future__ import annotations

import json
import sqlite3
import zlib
from typing import Any

from patriot.board.codec import (
    KEYFRAME_EVERY,
    BlockIndex,
    BlockMember,
    block_index,
    decode_block,
    decode_delta,
    encode_delta,
    pack,
    pack_block,
    pack_delta,
    unpack,
    unpack_delta,
)
from patriot.board.log_records import Event

#: ``events.codec``: JSON text, zlib of the JSON (a keyframe), zlib of a delta's JSON, a delta
#: with its integer columns packed as binary, a block of poses records (see codec). The store
#: writes keyframes and packed deltas and folds each finished run of them into a block; rows in
#: the older delta form stay readable as they are.
CODEC_TEXT, CODEC_KEYFRAME, CODEC_DELTA, CODEC_PACKED_DELTA, CODEC_BLOCK = 0, 1, 2, 3, 4
#: The codecs whose rows need the run's previous poses record to decode.
DELTA_CODECS = (CODEC_DELTA, CODEC_PACKED_DELTA)
#: The columns of a row that :func:`decode_row` reads, in its order.
ROW_COLUMNS = "seq, t, wall, kind, payload, run, codec"


def encode_row(
    kind: str, payload: dict[str, Any], previous: dict[str, Any] | None, count: int
) -> tuple[int, bytes | str]:
    """The ``(codec, payload column)`` of a new event of ``kind``; for a poses record, ``previous``
    is its run's last poses record (None: the first) and ``count`` how many the run holds: every
    :data:`KEYFRAME_EVERY`-th is a keyframe, the others packed deltas against ``previous``."""
    if kind != "poses":
        return CODEC_TEXT, json.dumps(payload, separators=(",", ":"), allow_nan=False)
    if previous is None or count % KEYFRAME_EVERY == 0:
        return CODEC_KEYFRAME, pack(payload)
    return CODEC_PACKED_DELTA, pack_delta(encode_delta(previous, payload))


def block_index_at(db: sqlite3.Connection, seq: int) -> BlockIndex:
    """The index (sequence numbers, board and wall times) of the block row at ``seq``."""
    (blob,) = db.execute("SELECT payload FROM events WHERE seq = ?", (seq,)).fetchone()
    return block_index(blob)


def fold_before(db: sqlite3.Connection, run: int, keyframe_seq: int) -> None:
    """Fold run ``run``'s last keyframe and the packed deltas after it (all before event
    ``keyframe_seq``, the run's new keyframe) into one block row, which takes the keyframe's seq;
    nothing changes when they are not that (already a block, or an older board's deltas)."""
    start = db.execute(
        "SELECT MAX(seq) FROM events WHERE run = ? AND kind = 'poses' AND codec IN (?, ?) AND seq < ?",
        (run, CODEC_KEYFRAME, CODEC_BLOCK, keyframe_seq),
    ).fetchone()[0]
    if start is None:
        return
    rows = db.execute(
        "SELECT seq, t, wall, payload, codec FROM events"  # +run: walk seq, not the run's index
        " WHERE +run = ? AND kind = 'poses' AND seq >= ? AND seq < ? ORDER BY seq",
        (run, start, keyframe_seq),
    ).fetchall()
    codecs = [row[4] for row in rows]
    if len(rows) < 2 or codecs[0] != CODEC_KEYFRAME or set(codecs[1:]) != {CODEC_PACKED_DELTA}:
        return
    members = [BlockMember(seq, t, wall, zlib.decompress(blob)) for seq, t, wall, blob, _ in rows]
    marks = ",".join("?" * len(members))
    db.execute(
        f"DELETE FROM events WHERE run = ? AND kind = 'poses' AND seq IN ({marks})",
        (run, *(m.seq for m in members)),
    )
    insert_block(db, run, members)


def insert_block(db: sqlite3.Connection, run: int, members: list[BlockMember]) -> None:
    """One block row of ``members`` (consecutive poses records of run ``run``, the first a whole
    record) at its first record's seq."""
    db.execute(
        "INSERT INTO events (seq, t, wall, kind, payload, run, codec, span, last_seq, last_t)"
        " VALUES (?, ?, ?, 'poses', ?, ?, ?, ?, ?, ?)",
        (
            members[0].seq, members[0].t, members[0].wall, pack_block(members), run, CODEC_BLOCK,
            len(members), members[-1].seq, members[-1].t,
        ),
    )  # fmt: skip


def decode_block_row(row: tuple, tails: dict[int, dict[str, Any]]) -> list[Event]:
    """A block row (:data:`ROW_COLUMNS`)'s records as :class:`Event` s; ``tails`` gets its run's
    last record."""
    _, _, _, kind, payload, run, _ = row
    events = [Event(m.seq, m.t, m.wall, kind, record, run) for m, record in decode_block(payload)]
    tails[run] = events[-1].payload
    return events


def decode_row(row: tuple, tails: dict[int, dict[str, Any]]) -> Event:
    """One row (:data:`ROW_COLUMNS`) that is not a block as an :class:`Event`; ``tails`` holds each
    run's previous poses record (a delta's base) and gets this one."""
    seq, t, wall, kind, payload, run, codec = row
    if codec == CODEC_TEXT:
        data = json.loads(payload)
    elif codec == CODEC_KEYFRAME:
        data = unpack(payload)
    elif codec == CODEC_DELTA:
        data = decode_delta(unpack(payload), tails[run])
    else:
        data = decode_delta(unpack_delta(payload), tails[run])
    if kind == "poses":
        tails[run] = data
    return Event(seq, t, wall, kind, data, run)
