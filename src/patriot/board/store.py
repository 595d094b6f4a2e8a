"""The board's append-only event log in SQLite (stdlib ``sqlite3``, WAL journal).

Every pose update and operator action is one row, committed (and fsynced, ``synchronous=FULL``)
before :meth:`EventStore.append` returns, so an acknowledged HTTP request survives a crash of the
board process or of the machine. The board's state is rebuilt by replaying the log in ``seq`` order.

Event kinds: ``"poses"`` (payload: one poses record, SPEC 3), ``"label"`` (payload: ``id`` plus the
label fields set) and ``"markers"`` (payload: ``id`` plus the marker fields set). Each event carries
``t``, the board time in seconds (the poses record's ``t``; for an operator action, the board time
when it was made), and ``wall``, the Unix time it was received.

The ``snapshots`` table is only a cache of the state after some event ``seq`` (so a restart or a
history query replays from the nearest one, not from the start); the log alone is the truth.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import platformdirs

from patriot.errors import PatriotError

EVENT_KINDS = ("poses", "label", "markers")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS events (
    seq     INTEGER PRIMARY KEY AUTOINCREMENT,
    t       REAL    NOT NULL,
    wall    REAL    NOT NULL,
    kind    TEXT    NOT NULL CHECK (kind IN ('poses', 'label', 'markers')),
    payload TEXT    NOT NULL
);
CREATE INDEX IF NOT EXISTS events_t ON events (t);
CREATE TABLE IF NOT EXISTS snapshots (
    seq     INTEGER PRIMARY KEY,
    version INTEGER NOT NULL,
    state   TEXT    NOT NULL
);
"""


def default_db_path() -> Path:
    """The default event log: ``board.sqlite3`` in the user's data directory for "patriot"."""
    return Path(platformdirs.user_data_dir("patriot")) / "board.sqlite3"


@dataclass(frozen=True)
class Event:
    """One row of the log: sequence number, board time t [s], receive time wall [Unix s]."""

    seq: int
    t: float
    wall: float
    kind: str
    payload: dict[str, Any]


class EventStore:
    """An append-only event log in one SQLite file, safe to share between threads.

    >>> store = EventStore(":memory:")
    >>> store.append("label", {"id": "T1", "side_number": "101"}, t=0.0)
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
            self._db.executescript(_SCHEMA)
        except sqlite3.DatabaseError as exc:
            raise PatriotError(f"{self.path}: not a usable board database ({exc})") from None
        self._lock = threading.Lock()

    def append(self, kind: str, payload: dict[str, Any], t: float, wall: float | None = None) -> int:
        """Append one event and commit it; returns its sequence number. ``wall``: when it was
        received [Unix s], default now."""
        if kind not in EVENT_KINDS:
            raise ValueError(f"unknown event kind {kind!r}")
        text = json.dumps(payload, separators=(",", ":"), allow_nan=False)
        with self._lock:
            cursor = self._db.execute(
                "INSERT INTO events (t, wall, kind, payload) VALUES (?, ?, ?, ?)",
                (float(t), time.time() if wall is None else float(wall), kind, text),
            )
            return int(cursor.lastrowid)

    def events(self, after_seq: int = 0, until_seq: int | None = None, chunk: int = 2000) -> Iterator[Event]:
        """Events with ``after_seq < seq <= until_seq`` in log order (all of them by default).

        Rows are read ``chunk`` at a time, so replaying a long log does not load it whole.
        """
        last = after_seq
        limit = until_seq if until_seq is not None else -1
        while True:
            with self._lock:
                rows = self._db.execute(
                    "SELECT seq, t, wall, kind, payload FROM events"
                    " WHERE seq > ? AND (? < 0 OR seq <= ?) ORDER BY seq LIMIT ?",
                    (last, limit, limit, chunk),
                ).fetchall()
            for seq, t, wall, kind, payload in rows:
                yield Event(seq, t, wall, kind, json.loads(payload))
            if len(rows) < chunk:
                return
            last = rows[-1][0]

    def save_snapshot(self, seq: int, version: int, state: dict[str, Any]) -> None:
        """Cache the state after event ``seq`` (written by the board; a lost one costs only time)."""
        text = json.dumps(state, separators=(",", ":"), allow_nan=False)
        with self._lock:
            self._db.execute(
                "INSERT OR REPLACE INTO snapshots (seq, version, state) VALUES (?, ?, ?)",
                (seq, version, text),
            )

    def snapshot_at_or_before(self, seq: int | None, version: int) -> tuple[int, dict[str, Any]] | None:
        """The newest cached state of this ``version`` at or before event ``seq`` (None: newest)."""
        with self._lock:
            row = self._db.execute(
                "SELECT seq, state FROM snapshots WHERE version = ? AND (? IS NULL OR seq <= ?)"
                " ORDER BY seq DESC LIMIT 1",
                (version, seq, seq),
            ).fetchone()
        return None if row is None else (int(row[0]), json.loads(row[1]))

    def last_seq_at(self, t: float) -> int:
        """Sequence number of the last event up to board time ``t`` (0 if none).

        Board time is assumed non-decreasing along the log (one tracker run per database).
        """
        with self._lock:
            row = self._db.execute("SELECT MAX(seq) FROM events WHERE t <= ?", (float(t),)).fetchone()
        return int(row[0] or 0)

    def time_range(self) -> tuple[float | None, float | None]:
        """(first, last) board time in the log, (None, None) when it is empty."""
        with self._lock:
            first, last = self._db.execute("SELECT MIN(t), MAX(t) FROM events").fetchone()
        return first, last

    def __len__(self) -> int:
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM events").fetchone()[0])

    def close(self) -> None:
        with self._lock:
            self._db.close()
