"""The event log's SQLite tables (stdlib ``sqlite3``), the upgrade of an older board's log to them,
and the write transaction every change of several statements runs in.

Tables: ``runs`` (one row per feed run), ``events`` (one row per event, or per *block* of poses
records: :mod:`patriot.board.log_blocks`), ``snapshots`` (a cache of a run's state after some
event; the log alone is the truth) and ``audit`` (refused writes). ``PRAGMA user_version`` holds
:data:`SCHEMA_VERSION`.

A log written before runs existed is converted when first opened: its events are split into runs
wherever board time goes backwards (a writer that started again from t = 0). A log from before
corrections or danger alerts has its events table rebuilt once (its CHECK constraint names the
event kinds).
"""

from __future__ import annotations

import sqlite3
import time
from collections.abc import Callable
from typing import TypeVar

from patriot.board.log_records import EVENT_KINDS, UNREGISTERED, new_run_id

SCHEMA_VERSION = 5
_BLOCK_COLUMNS = ("span INTEGER NOT NULL DEFAULT 1", "last_seq INTEGER", "last_t REAL")
_Result = TypeVar("_Result")

_EVENTS = """
CREATE TABLE IF NOT EXISTS {name} (
    seq     INTEGER PRIMARY KEY AUTOINCREMENT,
    t       REAL    NOT NULL,
    wall    REAL    NOT NULL,
    kind    TEXT    NOT NULL CHECK (kind IN ('poses', 'label', 'markers', 'correction', 'alert', 'danger')),
    payload BLOB    NOT NULL,
    run     INTEGER NOT NULL,
    codec   INTEGER NOT NULL DEFAULT 0,
    span     INTEGER NOT NULL DEFAULT 1,  -- events in the row (a block's records)
    last_seq INTEGER,                     -- a block's last record's seq (NULL: the row's seq)
    last_t   REAL                         -- and its board time (NULL: the row's t)
);
"""
_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    key             INTEGER PRIMARY KEY AUTOINCREMENT,
    id              TEXT    NOT NULL UNIQUE,
    started_wall    REAL    NOT NULL,
    registered_wall REAL    NOT NULL,
    source          TEXT    NOT NULL DEFAULT ''
);
DROP INDEX IF EXISTS events_run;  -- (run) alone: events_run_t serves every query on run
CREATE INDEX IF NOT EXISTS events_run_t ON events (run, t);
CREATE INDEX IF NOT EXISTS events_corrections ON events (run, seq) WHERE kind = 'correction';
CREATE INDEX IF NOT EXISTS events_alerts ON events (run, seq) WHERE kind = 'alert';
-- every column but the payload: counts, extents, cuts and block look-ups read this index alone
-- (a block's payload overflows its page, and a row's columns after it are read through it)
CREATE INDEX IF NOT EXISTS events_rows ON events (run, kind, codec, t, wall, span, last_seq, last_t);
CREATE TABLE IF NOT EXISTS snapshots (
    seq     INTEGER PRIMARY KEY,
    run     INTEGER NOT NULL,
    version INTEGER NOT NULL,
    state   BLOB    NOT NULL
);
CREATE INDEX IF NOT EXISTS snapshots_run ON snapshots (run, seq);
CREATE TABLE IF NOT EXISTS audit (
    id     INTEGER PRIMARY KEY AUTOINCREMENT,
    wall   REAL    NOT NULL,
    what   TEXT    NOT NULL,
    status INTEGER NOT NULL,
    client TEXT    NOT NULL,
    route  TEXT    NOT NULL,
    detail TEXT    NOT NULL DEFAULT ''
);
"""


def in_transaction(db: sqlite3.Connection, work: Callable[[], _Result]) -> _Result:
    """``work()`` inside one write transaction of ``db`` (opened with ``isolation_level=None``; the
    caller holds the store's lock): all of it is committed or none."""
    db.execute("BEGIN IMMEDIATE")
    try:
        result = work()
        db.execute("COMMIT")
    except BaseException:
        db.execute("ROLLBACK")
        raise
    return result


def open_schema(db: sqlite3.Connection) -> None:
    """Create the tables of an empty log, or bring an older log's up to :data:`SCHEMA_VERSION`
    (module doc), in one transaction. A log of a newer schema is a ``sqlite3.DatabaseError``."""
    version = db.execute("PRAGMA user_version").fetchone()[0]
    if version > SCHEMA_VERSION:
        raise sqlite3.DatabaseError(f"written by a newer board (schema {version})")
    has_events = db.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'events'").fetchone()
    unversioned = has_events is not None and version < SCHEMA_VERSION

    def upgrade() -> None:
        if unversioned and version < 2:
            db.execute("ALTER TABLE events ADD COLUMN run INTEGER NOT NULL DEFAULT 0")
            db.execute("ALTER TABLE events ADD COLUMN codec INTEGER NOT NULL DEFAULT 0")
            db.execute("DROP TABLE IF EXISTS snapshots")  # a cache, in the old layout
        if unversioned:
            _upgrade_events(db)
        for statement in (_EVENTS.format(name="events") + _SCHEMA).split(";"):
            if statement.strip():
                db.execute(statement)
        if unversioned and version < 2:
            _split_into_runs(db)
        db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    in_transaction(db, upgrade)


def _upgrade_events(db: sqlite3.Connection) -> None:
    """Bring an older log's events table to this schema: the block columns added where missing,
    and the table rebuilt where its CHECK constraint (which SQLite cannot alter) lacks an event
    kind of :data:`EVENT_KINDS`."""
    columns = {row[1] for row in db.execute("PRAGMA table_info(events)")}
    (sql,) = db.execute("SELECT sql FROM sqlite_master WHERE type = 'table' AND name = 'events'").fetchone()
    if all(f"'{kind}'" in sql for kind in EVENT_KINDS):
        for column in _BLOCK_COLUMNS:
            if column.split()[0] not in columns:
                db.execute(f"ALTER TABLE events ADD COLUMN {column}")
        return
    kept = [
        name
        for name in ("seq", "t", "wall", "kind", "payload", "run", "codec", "span", "last_seq", "last_t")
        if name in columns
    ]
    _allow_every_kind(db, kept)


def _allow_every_kind(db: sqlite3.Connection, columns: list[str]) -> None:
    """Rebuild an older log's events table with every event kind allowed, its ``columns`` copied
    (the block columns it lacks take their defaults); rows, sequence numbers and the next number
    are kept."""
    db.execute(_EVENTS.format(name="events_rebuilt"))
    names = ", ".join(columns)
    db.execute(f"INSERT INTO events_rebuilt ({names}) SELECT {names} FROM events ORDER BY seq")
    last = db.execute("SELECT seq FROM sqlite_sequence WHERE name = 'events'").fetchone()
    db.execute("DROP TABLE events")
    db.execute("ALTER TABLE events_rebuilt RENAME TO events")
    if last is not None:  # AUTOINCREMENT never reuses a number, even one whose row was deleted
        db.execute("UPDATE sqlite_sequence SET seq = MAX(seq, ?) WHERE name = 'events'", last)


def _split_into_runs(db: sqlite3.Connection) -> None:
    """Give a log from before runs its runs: a new run wherever board time goes backwards."""
    key, last_t = None, None
    for seq, t, wall in db.execute("SELECT seq, t, wall FROM events ORDER BY seq").fetchall():
        if key is None or t < last_t:
            key = db.execute(
                "INSERT INTO runs (id, started_wall, registered_wall, source) VALUES (?, ?, ?, ?)",
                (new_run_id(wall), wall, time.time(), UNREGISTERED),
            ).lastrowid
        db.execute("UPDATE events SET run = ? WHERE seq = ?", (key, seq))
        last_t = t
