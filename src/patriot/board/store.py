"""The board's append-only event log in SQLite (stdlib ``sqlite3``, WAL journal), kept per feed run.

A *run* is one feed into the board (one ``patriot track --board`` or ``patriot live --board`` run,
one ``patriot board --replay``): a row of ``runs`` with its id, the wall-clock time it started and
who fed it. Every pose update and operator action is one :class:`~patriot.board.log_records.Event`
of one run, committed (and fsynced, ``synchronous=FULL``) before :meth:`EventStore.append` returns,
so an acknowledged HTTP request survives a crash of the board process or of the machine. A run's
picture is rebuilt by replaying its events in ``seq`` order; ``seq`` is one sequence over the whole
log. :meth:`EventStore.events` gives every event back exact, at its own ``seq``, ``t`` and ``wall``.

The parts: the typed rows (:mod:`patriot.board.log_records`), the tables and their upgrades from
older boards (:mod:`patriot.board.log_schema`), how a row holds its event, poses records folded
into blocks (:mod:`patriot.board.log_blocks`, :mod:`patriot.board.codec`), and deleting old history
(:mod:`patriot.board.log_retention`). The ``snapshots`` table is only a cache of a run's state
after some event ``seq`` (so a restart or a history query replays from the nearest one, not from
the start); the log alone is the truth. ``audit`` records rejected writes (401/403): when, from
which client address, on which route.
"""

from __future__ import annotations

import heapq
import sqlite3
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

import platformdirs

from patriot.board.codec import pack, unpack
from patriot.board.log_blocks import (
    CODEC_BLOCK,
    CODEC_KEYFRAME,
    DELTA_CODECS,
    ROW_COLUMNS,
    block_index_at,
    decode_block_row,
    decode_row,
    encode_row,
    fold_before,
)
from patriot.board.log_records import (
    EVENT_KINDS,
    UNREGISTERED,
    Event,
    RejectedWrite,
    Run,
    RunConflict,
    RunExtent,
    new_run_id,
)
from patriot.board.log_retention import cut_run, cut_seq, delete_runs
from patriot.board.log_schema import in_transaction, open_schema
from patriot.errors import PatriotError

_RUN_COLUMNS = "key, id, started_wall, registered_wall, source"  # a row of runs, as Run takes it


def default_db_path() -> Path:
    """The default event log: ``board.sqlite3`` in the user's data directory for "patriot"."""
    return Path(platformdirs.user_data_dir("patriot")) / "board.sqlite3"


class EventStore:
    """An append-only event log of feed runs in one SQLite file, safe to share between threads.

    >>> store = EventStore(":memory:")
    >>> run = store.add_run("20250301T101500Z-3fa2c1", started_wall=1740823700.0, source="doc")
    >>> store.append("poses", {"frame": 0, "t": 0.0, "camera": None, "assets": []}, t=0.0, run=run.key)
    1
    """

    def __init__(self, path: str | Path) -> None:
        self.path = str(path)
        if self.path != ":memory:":
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        try:
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            open_schema(self._db)
        except sqlite3.DatabaseError as exc:
            raise PatriotError(f"{self.path}: not a usable board database ({exc})") from None
        self._lock = threading.RLock()
        # per run key: (its last poses record, how many poses records it holds)
        self._tails: dict[int, tuple[dict[str, Any], int]] = {}

    # -- runs -------------------------------------------------------------------------------------

    def add_run(
        self, run_id: str, started_wall: float, source: str = "", registered_wall: float | None = None
    ) -> Run:
        """Register a run (or return it, if ``run_id`` is already registered with this start time);
        the same id with another start time is a :class:`RunConflict`."""
        with self._lock:
            existing = self._run_row("id = ?", run_id)
            if existing is not None:
                if existing.started_wall != float(started_wall):
                    raise RunConflict(
                        f"run {run_id!r} is already registered, started at {existing.started_wall}"
                    )
                return existing
            registered = time.time() if registered_wall is None else float(registered_wall)
            key = self._db.execute(
                "INSERT INTO runs (id, started_wall, registered_wall, source) VALUES (?, ?, ?, ?)",
                (run_id, float(started_wall), registered, source),
            ).lastrowid
            return Run(int(key), run_id, float(started_wall), registered, source)

    def _run_row(self, where: str, value: Any) -> Run | None:
        row = self._db.execute(f"SELECT {_RUN_COLUMNS} FROM runs WHERE {where}", (value,)).fetchone()
        return None if row is None else Run(*row)

    def run(self, run_id: str) -> Run | None:
        """The run registered as ``run_id``, or None."""
        with self._lock:
            return self._run_row("id = ?", run_id)

    def runs(self) -> list[Run]:
        """Every run, oldest registration first."""
        with self._lock:
            rows = self._db.execute(f"SELECT {_RUN_COLUMNS} FROM runs ORDER BY key").fetchall()
        return [Run(*row) for row in rows]

    def extent(self, run: int) -> RunExtent:
        """Board-time range, counts and last wall time of run ``run`` (a run key)."""
        with self._lock:
            first, last, count = self._db.execute(
                "SELECT MIN(t), MAX(COALESCE(last_t, t)), SUM(span) FROM events WHERE run = ?", (run,)
            ).fetchone()
            records = self._db.execute(
                "SELECT SUM(span) FROM events WHERE run = ? AND kind = 'poses'", (run,)
            ).fetchone()[0]
            newest = self._db.execute(
                "SELECT seq, codec, wall FROM events WHERE run = ? ORDER BY COALESCE(last_seq, seq) DESC LIMIT 1",
                (run,),
            ).fetchone()
            if newest is not None and newest[1] == CODEC_BLOCK:
                newest = (newest[0], newest[1], block_index_at(self._db, newest[0]).walls[-1])
        wall = None if newest is None else newest[2]
        return RunExtent(first, last, int(count or 0), int(records or 0), wall)

    def delete_runs(self, keys: list[int]) -> None:
        """Delete whole runs: their events, snapshots and registrations, in one transaction."""
        if not keys:
            return
        with self._lock:
            delete_runs(self._db, keys)
            for key in keys:
                self._tails.pop(key, None)

    def cut_run_before(self, run: int, cutoff_wall: float) -> int:
        """Delete run ``run``'s poses records up to the last one received before ``cutoff_wall``
        [Unix s], always keeping its last record; returns how many were deleted. What is kept
        replays exactly (:mod:`patriot.board.log_retention`); operator events stay. One
        transaction: a crash leaves the run as it was."""
        with self._lock:
            cut = cut_seq(self._db, run, cutoff_wall)
            if cut is None:
                return 0
            deleted = in_transaction(
                self._db, lambda: cut_run(self._db, run, cut, lambda seq: self._record(run, seq))
            )
            self._tails.pop(run, None)  # its record count changed
            return deleted

    # -- events -----------------------------------------------------------------------------------

    def append(
        self, kind: str, payload: dict[str, Any], t: float, wall: float | None = None, run: int | None = None
    ) -> int:
        """Append one event to run ``run`` (a run key; default: the newest run, or a new
        unregistered one when there is none) and commit it; returns its sequence number.
        ``wall``: when it was received [Unix s], default now."""
        if kind not in EVENT_KINDS:
            raise ValueError(f"unknown event kind {kind!r}")
        wall = time.time() if wall is None else float(wall)
        if run is None:
            runs = self.runs()
            run = runs[-1].key if runs else self.add_run(new_run_id(wall), wall, UNREGISTERED).key
        with self._lock:
            previous, count = self._tail(run) if kind == "poses" else (None, 0)
            codec, blob = encode_row(kind, payload, previous, count)
            insert = (
                "INSERT INTO events (t, wall, kind, payload, run, codec) VALUES (?, ?, ?, ?, ?, ?)",
                (float(t), wall, kind, blob, run, codec),
            )

            def insert_and_fold() -> int:
                seq = self._db.execute(*insert).lastrowid
                fold_before(self._db, run, seq)
                return seq

            if codec == CODEC_KEYFRAME and previous is not None:
                # the new keyframe and the block of the records before it: one transaction
                seq = in_transaction(self._db, insert_and_fold)
            else:
                seq = self._db.execute(*insert).lastrowid
            if kind == "poses":  # only once committed
                self._tails[run] = (payload, count + 1)
            return int(seq)

    def _tail(self, run: int) -> tuple[dict[str, Any] | None, int]:
        """The run's last poses record and its number of poses records (cached; lock held)."""
        if run not in self._tails:
            count, last = self._db.execute(
                "SELECT SUM(span), MAX(COALESCE(last_seq, seq)) FROM events WHERE run = ? AND kind = 'poses'",
                (run,),
            ).fetchone()
            if last is None:
                return None, 0
            self._tails[run] = (self._record(run, last), int(count))
        return self._tails[run]

    def _record(self, run: int, seq: int) -> dict[str, Any]:
        """Run ``run``'s poses record at ``seq``, decoded whole."""
        (event,) = self.events(run, after_seq=seq - 1, until_seq=seq)
        return event.payload

    def events(
        self, run: int | None = None, after_seq: int = 0, until_seq: int | None = None, chunk: int = 2000
    ) -> Iterator[Event]:
        """Events of run ``run`` (a run key; None: every run) with ``after_seq < seq <= until_seq``,
        in log order, poses records decoded whole. Rows are read ``chunk`` at a time, so replaying a
        long log does not load it whole."""
        start = after_seq
        if run is not None:
            with self._lock:  # decoding starts at the keyframe the first wanted record builds on
                keyframe = self._db.execute(
                    "SELECT MAX(seq) FROM events"
                    " WHERE run = ? AND kind = 'poses' AND codec NOT IN (?, ?) AND seq <= ?",
                    (run, *DELTA_CODECS, after_seq),
                ).fetchone()[0]
            start = after_seq if keyframe is None else keyframe - 1
        elif after_seq:
            raise ValueError("events of every run are read from the start")
        limit = until_seq if until_seq is not None else -1
        where = "" if run is None else "+run = ? AND "  # +: read on in seq order, chunk by chunk
        tails: dict[int, dict[str, Any]] = {}
        # a block row (at its first record's seq) holds records whose seqs interleave with the rows
        # after it: they wait here, smallest seq first, until no row still to come is older
        waiting: list[tuple[int, Event]] = []

        def wanted(event: Event) -> bool:
            return event.seq > after_seq and (until_seq is None or event.seq <= until_seq)

        while True:
            with self._lock:
                rows = self._db.execute(
                    f"SELECT {ROW_COLUMNS} FROM events"
                    f" WHERE {where}seq > ? AND (? < 0 OR seq <= ?) ORDER BY seq LIMIT ?",
                    (*(() if run is None else (run,)), start, limit, limit, chunk),
                ).fetchall()
            for row in rows:
                while waiting and waiting[0][0] < row[0]:
                    event = heapq.heappop(waiting)[1]
                    if wanted(event):
                        yield event
                if row[6] == CODEC_BLOCK:
                    for event in decode_block_row(row, tails):
                        heapq.heappush(waiting, (event.seq, event))
                    continue
                event = decode_row(row, tails)
                if wanted(event):
                    yield event
            if len(rows) < chunk:
                break
            start = rows[-1][0]
        while waiting:
            event = heapq.heappop(waiting)[1]
            if wanted(event):
                yield event

    def corrections(self, run: int, after_seq: int = 0) -> list[Event]:
        """Run ``run``'s correction events with ``seq > after_seq``, in log order (an index holds
        only these rows, so a feed polling them does not scan its run's poses)."""
        return self._indexed_events(run, "correction", after_seq)

    def alerts(self, run: int, after_seq: int = 0) -> list[Event]:
        """Run ``run``'s ``alert`` events with ``seq > after_seq``, in log order (indexed on their
        own, as the corrections are)."""
        return self._indexed_events(run, "alert", after_seq)

    def _indexed_events(self, run: int, kind: Literal["correction", "alert"], after_seq: int) -> list[Event]:
        """Run ``run``'s events of ``kind`` (a kind with an index of its own) with ``seq > after_seq``."""
        with self._lock:
            rows = self._db.execute(  # the kind written out: SQLite uses a partial index only then
                f"SELECT {ROW_COLUMNS} FROM events WHERE run = ? AND kind = '{kind}' AND seq > ? ORDER BY seq",
                (run, after_seq),
            ).fetchall()
        return [decode_row(row, {}) for row in rows]

    def last_correction(self, run: int) -> int:
        """Sequence number of run ``run``'s newest correction event (0 if none)."""
        with self._lock:
            row = self._db.execute(
                "SELECT MAX(seq) FROM events WHERE run = ? AND kind = 'correction'", (run,)
            ).fetchone()
        return int(row[0] or 0)

    def last_seq_at(self, run: int, t: float) -> int:
        """Sequence number of run ``run``'s last event up to board time ``t`` (0 if none).
        Board time never goes backwards within a run (the board refuses such records)."""
        with self._lock:
            row = self._db.execute(  # the newest row beginning by t: (run, t) holds it
                "SELECT MAX(seq) FROM events WHERE run = ? AND t <= ?", (run, float(t))
            ).fetchone()[0]
            # a run's blocks follow one another in t and seq, so records after that row up to t
            # can only be in the block that begins last by t
            block = self._db.execute(
                "SELECT seq, last_seq, last_t FROM events INDEXED BY events_rows"
                " WHERE run = ? AND kind = 'poses' AND codec = ? AND t <= ? ORDER BY t DESC, seq DESC LIMIT 1",
                (run, CODEC_BLOCK, float(t)),
            ).fetchone()
            inside = 0
            if block is not None and block[2] <= t:
                inside = block[1]
            elif block is not None:
                index = block_index_at(self._db, block[0])
                inside = max(seq for seq, at in zip(index.seqs, index.ts, strict=True) if at <= t)
        return max(int(row or 0), inside)

    def __len__(self) -> int:
        with self._lock:
            return int(self._db.execute("SELECT COALESCE(SUM(span), 0) FROM events").fetchone()[0])

    # -- snapshots --------------------------------------------------------------------------------

    def save_snapshot(self, seq: int, run: int, version: int, state: dict[str, Any]) -> None:
        """Cache run ``run``'s state after event ``seq`` (a lost one costs only time)."""
        with self._lock:
            self._db.execute(
                "INSERT OR REPLACE INTO snapshots (seq, run, version, state) VALUES (?, ?, ?, ?)",
                (seq, run, version, pack(state)),
            )

    def snapshot_at_or_before(
        self, run: int, seq: int | None, version: int
    ) -> tuple[int, dict[str, Any]] | None:
        """Run ``run``'s newest cached state of this ``version`` at or before event ``seq``
        (None: its newest)."""
        with self._lock:
            row = self._db.execute(
                "SELECT seq, state FROM snapshots WHERE run = ? AND version = ? AND (? IS NULL OR seq <= ?)"
                " ORDER BY seq DESC LIMIT 1",
                (run, version, seq, seq),
            ).fetchone()
        return None if row is None else (int(row[0]), unpack(row[1]))

    # -- audit ------------------------------------------------------------------------------------

    def log_rejected(
        self, status: int, client: str, route: str, detail: str, wall: float | None = None
    ) -> None:
        """Record a refused write (HTTP ``status``) from ``client`` on ``route``."""
        with self._lock:
            self._db.execute(
                "INSERT INTO audit (wall, what, status, client, route, detail) VALUES (?, ?, ?, ?, ?, ?)",
                (time.time() if wall is None else wall, "write rejected", status, client, route, detail),
            )

    def rejected_writes(self) -> list[RejectedWrite]:
        """Every refused write in the audit table, oldest first."""
        with self._lock:
            rows = self._db.execute(
                "SELECT wall, status, client, route, detail FROM audit ORDER BY id"
            ).fetchall()
        return [RejectedWrite(*row) for row in rows]

    def delete_rejected_before(self, cutoff_wall: float) -> int:
        """Delete the audit rows of writes refused before ``cutoff_wall`` [Unix s]; returns how many."""
        with self._lock:
            return self._db.execute("DELETE FROM audit WHERE wall < ?", (float(cutoff_wall),)).rowcount

    def close(self) -> None:
        with self._lock:
            self._db.close()
