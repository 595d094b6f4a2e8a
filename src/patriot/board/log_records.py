"""The typed rows of the board's event log (:mod:`patriot.board.store`): events, runs, what a run
holds, refused writes; and the ids of runs.

Event kinds: ``"poses"`` (payload: one poses record, SPEC 3), ``"label"`` (payload: ``id`` plus the
label fields set), ``"markers"`` (payload: ``id`` plus the marker fields set) and ``"correction"``
(an operator's place, move, remove, merge or undo: ``action``, ``who``, ``id``, ``merged_id``,
``undoes``, ``before``, ``after``; :mod:`patriot.board.corrections`), ``"alert"`` (a danger
alert's start or end, :mod:`patriot.board.danger`) and ``"danger"`` (an operator's danger setting:
``setting``, ``value``, ``who``). Each event carries ``t``, the board time in seconds (the poses
record's ``t``; for an operator action, the board time when it was made), and ``wall``, the Unix
time it was received.
"""

from __future__ import annotations

import secrets
import time
from dataclasses import dataclass
from typing import Any

EVENT_KINDS = ("poses", "label", "markers", "correction", "alert", "danger")
#: The source of the runs the board opens itself, for records posted without a run.
UNREGISTERED = "unregistered"


def new_run_id(started_wall: float) -> str:
    """A fresh run id: the UTC start time and 6 random hex digits, e.g. ``20250301T101500Z-3fa2c1``."""
    return time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(started_wall)) + "-" + secrets.token_hex(3)


@dataclass(frozen=True)
class Event:
    """One event of the log: sequence number, board time t [s], receive time wall [Unix s], its
    kind (one of :data:`EVENT_KINDS`), its payload (a poses record decoded whole) and the key of
    its run."""

    seq: int
    t: float
    wall: float
    kind: str
    payload: dict[str, Any]
    run: int = 0


@dataclass(frozen=True)
class Run:
    """One feed run: ``key`` (the log's own number for it), ``id`` (the feed's name for it),
    ``started_wall`` (when the feed started, Unix s), ``registered_wall`` (when the board stored
    it, Unix s) and ``source`` (what fed it, e.g. ``patriot live``)."""

    key: int
    id: str
    started_wall: float
    registered_wall: float
    source: str


@dataclass(frozen=True)
class RunExtent:
    """What a run holds: board time of its first and last event [s] (None when empty), number of
    events and of poses records, and the wall time of its last event [Unix s] (None when empty)."""

    t_first: float | None
    t_last: float | None
    events: int
    records: int
    last_wall: float | None


@dataclass(frozen=True)
class RejectedWrite:
    """One audit row: a write refused with HTTP ``status`` at ``wall`` [Unix s]."""

    wall: float
    status: int
    client: str
    route: str
    detail: str


class RunConflict(ValueError):
    """A run id is already registered with another start time."""
