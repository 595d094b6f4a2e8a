"""The board's core, without HTTP: event log + live state + push to viewers, usable in-process.

The board shows the *current run*: the feed run registered last (:mod:`patriot.board.store`). A
feed registers its run when it starts (:meth:`BoardService.start_run`), which makes it current (the
page then shows an empty deck until its first record), and posts its records into it. Records of
an older run are still logged in that run's history. Operator labels, markers and corrections
(:meth:`BoardService.correct`: place, move, remove, merge, undo, each checked against the picture
by :mod:`patriot.board.correction_plans`) belong to the current run, since they name its track ids.

A record older than its run's latest (smaller ``t``) is refused (:class:`OutOfOrder`, HTTP 409):
a run's history is append-only. A record posted without a run goes to the newest *unregistered*
run, which the board opens itself when there is none or when the record is older than that run's
latest (a writer that started again from t = 0, as writers that do not register runs do).

Each write is appended to the :class:`EventStore` and committed, then applied to the current
run's :class:`BoardState` and the new picture published to open pages, all under one lock so the
log order, the state and the pushes agree. Every ``snapshot_every`` events the state is cached in
the store's snapshots table, so a restart and a history query replay the log from the nearest
snapshot rather than from the start of the run.

After each event of the current run the board logs the danger alerts it calls for
(:mod:`patriot.board.danger`: a person entering or leaving an active danger area), as ``alert``
events of the run, before the new picture is published.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any

from tqdm import tqdm

from patriot.assets import Deck, load_deck
from patriot.board.correction_plans import UnknownAsset, correction_json, plan_correction
from patriot.board.corrections import CorrectionRefused
from patriot.board.danger import alert_ends, alert_event_json, alert_transitions, danger_picture
from patriot.board.hub import Hub
from patriot.board.log_records import UNREGISTERED, Event, Run, new_run_id
from patriot.board.schemas import CorrectionIn, HealthIn, LabelIn, MarkersIn, PosesIn
from patriot.board.state import (
    STALE_AFTER_S,
    STATE_VERSION,
    BoardState,
    CameraHealthMessage,
    feed_json,
    landing_area,
    snapshot,
)
from patriot.board.store import EventStore


class UnknownRun(KeyError):
    """A run id the board has not registered."""


class OutOfOrder(ValueError):
    """A record older than its run's latest: a run's history is never rewritten."""


@dataclass
class RunStatus:
    """What the board keeps of each run without replaying it: its registration, the board-time
    range of its events [s], its number of poses records, and the wall time of its last event."""

    run: Run
    t_first: float | None
    t_last: float | None
    records: int
    last_wall: float | None
    last_correction: int = 0

    def to_json(self, current: bool) -> dict[str, Any]:
        return {
            "id": self.run.id,
            "started_wall": self.run.started_wall,
            "registered_wall": self.run.registered_wall,
            "source": self.run.source,
            "t_first": self.t_first,
            "t_last": self.t_last,
            "records": self.records,
            "last_wall": self.last_wall,
            "current": current,
        }


@dataclass(frozen=True)
class Retention:
    """What one retention pass deleted: the ids of whole runs, the number of poses records cut
    from the runs kept, and the number of audit rows."""

    runs: list[str]
    records: int
    audit_rows: int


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
        snapshot_every: int = 250,
        progress: bool = False,
    ) -> None:
        self.store = store
        self.deck = deck if deck is not None else load_deck()
        landing_area(self.deck)  # a landing area the foul-deck test cannot use fails here, not at a record
        self.stale_after_s = stale_after_s
        self.hub = Hub()
        self._snapshot_every = snapshot_every
        self._lock = threading.RLock()
        self._runs: dict[str, RunStatus] = {}
        for run in store.runs():
            extent = store.extent(run.key)
            self._runs[run.id] = RunStatus(
                run, extent.t_first, extent.t_last, extent.records, extent.last_wall,
                store.last_correction(run.key),
            )  # fmt: skip
        self._current: RunStatus | None = None
        self._state = BoardState()
        self._health: CameraHealthMessage | None = None  # the current run's newest, not logged
        self._pictures = 0
        if self._runs:
            self._switch_to(list(self._runs.values())[-1], progress)
        self._picture = self._render(self._state, self._current)

    def _switch_to(self, status: RunStatus, progress: bool = False) -> None:
        """Make ``status`` the current run, its state rebuilt from the log."""
        self._current = status
        self._health = None
        self._state = self._resume(status.run.key, None)
        remaining = self.store.extent(status.run.key).events - self._state.events
        events = tqdm(
            self.store.events(status.run.key, after_seq=self._state.seq), total=remaining,
            desc="board: replaying event log", unit="event", file=sys.stderr,
            disable=not progress or remaining < 20_000,
        )  # fmt: skip
        for event in events:
            self._apply(event)

    # -- runs -----------------------------------------------------------------------------------

    def start_run(
        self, run_id: str | None = None, started_wall: float | None = None, source: str = ""
    ) -> str:
        """Register a feed run (a new id when ``run_id`` is None) and make it current; returns its
        id. Registering an id again with the same start time is a no-op (a retried request); with
        another start time it is a :class:`~patriot.board.log_records.RunConflict`."""
        with self._lock:
            status, created = self._register(run_id, started_wall, source)
            if created:
                self._publish()
            return status.run.id

    def _register(
        self, run_id: str | None, started_wall: float | None, source: str
    ) -> tuple[RunStatus, bool]:
        """The run ``run_id`` registered (made current when new); whether it is new."""
        started = time.time() if started_wall is None else float(started_wall)
        run_id = run_id or new_run_id(started)
        if run_id in self._runs:
            self.store.add_run(run_id, started, source)  # raises RunConflict on another start time
            return self._runs[run_id], False
        run = self.store.add_run(run_id, started, source)
        if self._current is not None:
            self._end_alerts(self._current, "run ended")
        status = RunStatus(run, None, None, 0, None)
        self._runs[run.id] = status
        self._current = status
        self._state = BoardState()
        self._health = None
        return status, True

    def runs(self) -> list[dict[str, Any]]:
        """Every run (``GET /api/runs``), oldest registration first."""
        with self._lock:
            return [status.to_json(status is self._current) for status in self._runs.values()]

    @property
    def current_run(self) -> str | None:
        with self._lock:
            return None if self._current is None else self._current.run.id

    def drop_runs_before(self, cutoff_wall: float) -> list[str]:
        """Delete every run whose last event (or registration, if empty) is older than
        ``cutoff_wall`` [Unix s], except the current run; returns their ids."""
        with self._lock:
            old = [
                status
                for status in self._runs.values()
                if status is not self._current
                and (status.last_wall if status.last_wall is not None else status.run.registered_wall)
                < cutoff_wall
            ]
            self.store.delete_runs([status.run.key for status in old])
            for status in old:
                del self._runs[status.run.id]
            return [status.run.id for status in old]

    def retain(self, cutoff_wall: float) -> Retention:
        """Keep history received from ``cutoff_wall`` [Unix s] on (``patriot board --keep``): runs
        whose last event is older go whole (:meth:`drop_runs_before`, never the current run);
        every other run loses its poses records received before the cutoff, keeping at least its
        last one (:meth:`EventStore.cut_run_before`: what is kept replays exactly); refused writes
        in the audit table older than the cutoff go too."""
        with self._lock:
            dropped = self.drop_runs_before(cutoff_wall)
            cut = 0
            for status in self._runs.values():
                removed = self.store.cut_run_before(status.run.key, cutoff_wall)
                if removed:
                    extent = self.store.extent(status.run.key)
                    status.t_first, status.records = extent.t_first, extent.records
                    cut += removed
            audit = self.store.delete_rejected_before(cutoff_wall)
            if cut and self._current is not None:
                self._publish()  # the picture's time range starts later now
            return Retention(dropped, cut, audit)

    # -- writes ---------------------------------------------------------------------------------

    def ingest_poses(self, record: PosesIn | dict[str, Any], run_id: str | None = None) -> int:
        """Log and apply one poses record (SPEC 3) of run ``run_id`` (None: an unregistered
        writer's); returns the event's sequence number."""
        return self.post_poses(record, run_id)["seq"]

    def post_poses(self, record: PosesIn | dict[str, Any], run_id: str | None = None) -> dict[str, int]:
        """:meth:`ingest_poses`, replying ``{"seq": N, "corrections_seq": M}``: M is the seq of
        the run's newest correction (0: none), so a feed knows when to fetch them."""
        if not isinstance(record, PosesIn):
            record = PosesIn.model_validate(record)
        with self._lock:
            if run_id is None:
                status = self._unregistered_run(record.t)
            elif run_id in self._runs:
                status = self._runs[run_id]
            else:
                raise UnknownRun(run_id)
            if status.t_last is not None and record.t < status.t_last:
                raise OutOfOrder(
                    f"record t={record.t:g} s is older than run {status.run.id}'s latest (t={status.t_last:g} s):"
                    " a run's history is append-only; start a new run to feed from an earlier time"
                )
            seq = self._commit("poses", record.to_event(), record.t, status)
            return {"seq": seq, "corrections_seq": status.last_correction}

    def post_health(self, health: HealthIn | dict[str, Any], run_id: str) -> dict[str, bool]:
        """Show a camera-health message of run ``run_id`` (:class:`HealthIn`) on the live picture
        and push it; kept in memory only (a record's camera health is in the log). Replies
        ``{"shown": bool}``: false when the run is not the current one or the message is older
        than the one shown."""
        if not isinstance(health, HealthIn):
            health = HealthIn.model_validate(health)
        with self._lock:
            status = self._runs.get(run_id)
            if status is None:
                raise UnknownRun(run_id)
            if status is not self._current or (
                self._health is not None and health.measured_t < self._health.measured_t
            ):
                return {"shown": False}
            self._health = CameraHealthMessage(
                measured_t=health.measured_t,
                received_t=time.time(),
                processed_hz=health.processed_hz,
                cameras=[camera.model_dump() for camera in health.cameras],
            )
            # only the feed changes: the rest of the picture (assets, derived facts) stands
            self._picture = {**self._picture, "feed": feed_json(self._state.feed, self._health)}
            self._pictures += 1
            self.hub.publish(self._pictures, self.message())
            return {"shown": True}

    def _named_run(self, run_id: str | None) -> RunStatus | None:
        """Run ``run_id``, or the current run for None (None: there is none); an id the board has
        not registered is an :class:`UnknownRun`. Lock held."""
        if run_id is None:
            return self._current
        if run_id not in self._runs:
            raise UnknownRun(run_id)
        return self._runs[run_id]

    @property
    def _board_t(self) -> float:
        """The current run's board time [s] (0 before its first record): an operator action's t."""
        return self._state.t if self._state.t is not None else 0.0

    def _unregistered_run(self, t: float) -> RunStatus:
        """The run for a record posted without one (module doc)."""
        for status in reversed(self._runs.values()):
            if status.run.source == UNREGISTERED:
                if status.t_last is None or t >= status.t_last:
                    return status
                break
        return self._register(None, None, UNREGISTERED)[0]

    def set_label(self, asset_id: str, label: LabelIn) -> int:
        """Attach side number / squadron to a track id (the label then follows that id)."""
        return self._operator_action("label", asset_id, label.model_dump(exclude_none=True))

    def set_markers(self, asset_id: str, markers: MarkersIn) -> int:
        """Set status markers on a track id; fields not given keep their value."""
        return self._operator_action("markers", asset_id, markers.model_dump(exclude_none=True))

    def _operator_action(self, kind: str, asset_id: str, fields: dict[str, Any]) -> int:
        with self._lock:
            if self._current is None or asset_id not in self._state.known_ids:
                raise UnknownAsset(asset_id)
            return self._commit(kind, {"id": asset_id, **fields}, self._board_t, self._current)

    # -- corrections ----------------------------------------------------------------------------

    def correct(self, action: str, body: CorrectionIn, client: str) -> dict[str, Any]:
        """Log and apply one operator correction (``place``, ``move``, ``remove``, ``merge``,
        ``undo``; :mod:`patriot.board.corrections`) to the current run, made by ``body.operator``
        (else ``client``, the address it came from); returns it as ``GET .../corrections`` lists it.
        A correction the board cannot take is a :class:`CorrectionRefused` (404, 409 or 422)."""
        with self._lock:
            status = self._correctable(body.run)
            payload = {"action": action, "who": body.operator or client, "id": None, "merged_id": None}
            payload |= {"undoes": None, "before": None, "after": None}
            payload.update(plan_correction(action, body, self._state, self.deck, status.run.id))
            t = self._board_t
            seq = self._commit("correction", payload, t, status)
            status.last_correction = seq
            return correction_json(
                Event(seq, t, status.last_wall or 0.0, "correction", payload), status.run.id
            )

    def corrections(self, run_id: str | None = None, after_seq: int = 0) -> dict[str, Any]:
        """Run ``run_id``'s corrections (default: the current run's) after ``after_seq``, with the
        seq of its newest (``GET /api/runs/{run}/corrections``)."""
        with self._lock:
            status = self._named_run(run_id)
            if status is None:
                raise CorrectionRefused(409, "no run on the board")
        events = self.store.corrections(status.run.key)
        undone_by = {e.payload["undoes"]: e.seq for e in events if e.payload["action"] == "undo"}
        return {
            "run": status.run.id,
            "last": events[-1].seq if events else 0,
            "corrections": [
                correction_json(e, status.run.id, undone_by.get(e.seq)) for e in events if e.seq > after_seq
            ],
        }

    def _correctable(self, run_id: str | None) -> RunStatus:
        if self._current is None:
            raise CorrectionRefused(409, "no run on the board to correct")
        if run_id is not None and run_id != self._current.run.id:
            if run_id not in self._runs:
                raise UnknownRun(run_id)
            raise CorrectionRefused(
                409, f"run {run_id} is not the current run ({self._current.run.id}): reload the board"
            )
        return self._current

    def _commit(self, kind: str, payload: dict[str, Any], t: float, status: RunStatus) -> int:
        with self._lock:
            wall = time.time()
            seq = self.store.append(kind, payload, t, wall, run=status.run.key)
            status.t_first = t if status.t_first is None else min(status.t_first, t)
            status.t_last = t if status.t_last is None else max(status.t_last, t)
            status.records += kind == "poses"
            status.last_wall = wall
            if status is self._current:
                self._apply(Event(seq, t, wall, kind, payload, status.run.key))
                self._raise_alerts(status)
                self._publish()
            return seq

    # -- danger alerts (danger.py) --------------------------------------------------------------

    def _raise_alerts(self, status: RunStatus) -> None:
        """Log and apply the alert starts and ends the current picture calls for (lock held)."""
        self._log_alerts(status, alert_transitions(self._state, self.deck))

    def _end_alerts(self, status: RunStatus, reason: str) -> None:
        """End every alert open in the current run (lock held), e.g. when another run starts."""
        self._log_alerts(status, alert_ends(self._state, reason))

    def _log_alerts(self, status: RunStatus, payloads: list[dict[str, Any]]) -> None:
        t = self._board_t
        for payload in payloads:
            wall = time.time()
            seq = self.store.append("alert", payload, t, wall, run=status.run.key)
            status.last_wall = wall
            self._apply(Event(seq, t, wall, "alert", payload, status.run.key))

    def set_danger(self, setting: str, value: Any, who: str, run_id: str | None = None) -> int:
        """Log an operator's danger setting (``landing_area_clear``) in the current run (``run_id``,
        the run the operator sees, must be it: 409 otherwise, as for a correction)."""
        with self._lock:
            self._correctable(run_id)
            payload = {"setting": setting, "value": value, "who": who}
            return self._commit("danger", payload, self._board_t, self._current)

    def alerts(self, run_id: str | None = None, after_seq: int = 0) -> dict[str, Any]:
        """Run ``run_id``'s (default: the current run's) alert events after ``after_seq`` and,
        for the current run, the alerts open now (``GET /api/alerts``)."""
        with self._lock:
            status = self._named_run(run_id)
            if status is None:
                return {"run": None, "last": 0, "active": [], "events": []}
            active = self._picture["danger"]["alerts"] if status is self._current else []
        events = self.store.alerts(status.run.key)
        return {
            "run": status.run.id,
            "last": events[-1].seq if events else 0,
            "active": active,
            "events": [alert_event_json(e) for e in events if e.seq > after_seq],
        }

    def _publish(self) -> None:
        self._picture = self._render(self._state, self._current)
        self._pictures += 1
        self.hub.publish(self._pictures, self.message())

    def _apply(self, event: Event) -> None:
        self._state.apply(event)
        if self._snapshot_every and self._state.events % self._snapshot_every == 0:
            self.store.save_snapshot(event.seq, event.run, STATE_VERSION, self._state.to_json())

    def _resume(self, run: int, seq: int | None) -> BoardState:
        """Run ``run``'s state from its newest usable snapshot at or before ``seq`` (empty if none)."""
        try:
            cached = self.store.snapshot_at_or_before(run, seq, STATE_VERSION)
            if cached is not None:
                return BoardState.from_json(cached[1])
        except (KeyError, TypeError, ValueError):
            pass  # a damaged cache: replay the log instead
        return BoardState()

    # -- reads ----------------------------------------------------------------------------------

    def _render(
        self, state: BoardState, status: RunStatus | None, at_t: float | None = None
    ) -> dict[str, Any]:
        time_range = (None, None) if status is None else (status.t_first, status.t_last)
        live = at_t is None and status is not None and status is self._current
        health = self._health if live else None
        picture = snapshot(state, self.deck, time_range, self.stale_after_s, at_t, health)
        picture["run"] = None if status is None else status.run.id
        picture["danger"] = danger_picture(state, self.deck)
        return picture

    def state(self) -> dict[str, Any]:
        """The current run's picture (``GET /api/state``)."""
        with self._lock:
            return self._picture

    def message(self) -> str:
        """The current picture as the text pushed to pages: ``{"type": "state", "state": {...}}``."""
        with self._lock:
            return json.dumps({"type": "state", "state": self._picture}, separators=(",", ":"))

    @property
    def pictures(self) -> int:
        """How many pictures have been published (the push order of :attr:`hub`)."""
        with self._lock:
            return self._pictures

    @property
    def seq(self) -> int:
        with self._lock:
            return self._state.seq

    def history(self, t: float, run_id: str | None = None) -> dict[str, Any]:
        """The picture of run ``run_id`` (default: the current run) at its board time ``t`` [s]:
        every event of the run up to ``t`` replayed."""
        with self._lock:
            status = self._named_run(run_id)
            if status is None:
                return self._render(BoardState(), None, at_t=t)
        target = self.store.last_seq_at(status.run.key, t)
        start = self._resume(status.run.key, target) if target else BoardState()
        for event in self.store.events(status.run.key, after_seq=start.seq, until_seq=target):
            start.apply(event)
        with self._lock:
            return self._render(start, status, at_t=t)
