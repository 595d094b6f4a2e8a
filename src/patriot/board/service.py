"""The board's core, without HTTP: event log + live state + push to viewers, usable in-process.

Each write (a poses record, a label, markers) is appended to the :class:`EventStore` and committed,
then applied to the live :class:`BoardState`, then the new picture is published to open pages, all
under one lock so the log order, the state and the pushes agree. Every ``snapshot_every`` events
the state is cached in the store's snapshots table, so a restart and a history query replay the log
from the nearest snapshot rather than from the start.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from typing import Any

from tqdm import tqdm

from patriot.assets import Deck, load_deck
from patriot.board.hub import Hub
from patriot.board.schemas import LabelIn, MarkersIn, PosesIn
from patriot.board.state import STALE_AFTER_S, STATE_VERSION, BoardState, snapshot
from patriot.board.store import Event, EventStore


class UnknownAsset(KeyError):
    """An operator action names an id the board has never seen."""


class BoardService:
    """The live board over one event log. Thread-safe.

    ``stale_after_s`` [s of board time]: an asset not seen for longer is drawn as stale.
    ``progress``: show a progress bar (stderr) while a long log is replayed at start-up.
    """

    def __init__(
        self,
        store: EventStore,
        deck: Deck | None = None,
        stale_after_s: float = STALE_AFTER_S,
        snapshot_every: int = 1000,
        progress: bool = False,
    ) -> None:
        self.store = store
        self.deck = deck if deck is not None else load_deck()
        self.stale_after_s = stale_after_s
        self.hub = Hub()
        self._snapshot_every = snapshot_every
        self._lock = threading.RLock()
        self._time_range = store.time_range()
        self._state = self._resume(None)
        remaining = len(store) - self._state.seq
        events = tqdm(
            store.events(after_seq=self._state.seq), total=remaining, desc="board: replaying event log",
            unit="event", file=sys.stderr, disable=not progress or remaining < 20_000,
        )  # fmt: skip
        for event in events:
            self._apply(event)
        self._picture = self._render(self._state)

    # -- writes ---------------------------------------------------------------------------------

    def ingest_poses(self, record: PosesIn | dict[str, Any]) -> int:
        """Log and apply one poses record (SPEC 3); returns the event's sequence number."""
        if not isinstance(record, PosesIn):
            record = PosesIn.model_validate(record)
        return self._commit("poses", record.to_event(), record.t)

    def set_label(self, asset_id: str, label: LabelIn) -> int:
        """Attach side number / squadron to a track id (the label then follows that id)."""
        return self._operator_action("label", asset_id, label.model_dump(exclude_none=True))

    def set_markers(self, asset_id: str, markers: MarkersIn) -> int:
        """Set status markers on a track id; fields not given keep their value."""
        return self._operator_action("markers", asset_id, markers.model_dump(exclude_none=True))

    def _operator_action(self, kind: str, asset_id: str, fields: dict[str, Any]) -> int:
        with self._lock:
            if asset_id not in self._state.known_ids:
                raise UnknownAsset(asset_id)
            t = self._state.t if self._state.t is not None else 0.0
            return self._commit(kind, {"id": asset_id, **fields}, t)

    def _commit(self, kind: str, payload: dict[str, Any], t: float) -> int:
        with self._lock:
            wall = time.time()
            seq = self.store.append(kind, payload, t, wall)
            first, last = self._time_range
            self._time_range = (t if first is None else min(first, t), t if last is None else max(last, t))
            self._apply(Event(seq, t, wall, kind, payload))
            self._picture = self._render(self._state)
            self.hub.publish(seq, self.message())
            return seq

    def _apply(self, event: Event) -> None:
        self._state.apply(event)
        if self._snapshot_every and event.seq % self._snapshot_every == 0:
            self.store.save_snapshot(event.seq, STATE_VERSION, self._state.to_json())

    def _resume(self, seq: int | None) -> BoardState:
        """The state from the newest usable snapshot at or before ``seq`` (an empty one if none)."""
        try:
            cached = self.store.snapshot_at_or_before(seq, STATE_VERSION)
            if cached is not None:
                return BoardState.from_json(cached[1])
        except (KeyError, TypeError, ValueError):
            pass  # a damaged cache: replay the log instead
        return BoardState()

    # -- reads ----------------------------------------------------------------------------------

    def _render(self, state: BoardState, at_t: float | None = None) -> dict[str, Any]:
        return snapshot(state, self.deck, self._time_range, self.stale_after_s, at_t)

    def state(self) -> dict[str, Any]:
        """The current picture (``GET /api/state``)."""
        with self._lock:
            return self._picture

    def message(self) -> str:
        """The current picture as the text pushed to pages: ``{"type": "state", "state": {...}}``."""
        with self._lock:
            return json.dumps({"type": "state", "state": self._picture}, separators=(",", ":"))

    @property
    def seq(self) -> int:
        with self._lock:
            return self._state.seq

    def history(self, t: float) -> dict[str, Any]:
        """The picture at past board time ``t`` [s]: every event up to ``t`` replayed."""
        target = self.store.last_seq_at(t)
        start = self._resume(target)
        for event in self.store.events(after_seq=start.seq, until_seq=target):
            start.apply(event)
        with self._lock:
            return self._render(start, at_t=t)
