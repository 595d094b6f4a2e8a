"""The board's core, without HTTP: event log + live state + push to viewers, usable in-process.

The board shows the *current run*: the feed run registered last (:mod:`patriot.board.store`). A
feed registers its run when it starts (:meth:`BoardService.start_run`), which makes it current (the
page then shows an empty deck until its first record), and posts its records into it. Records of
an older run are still logged in that run's history. Operator labels, markers and corrections
(:meth:`BoardService.correct`: place, move, remove, merge, undo) belong to the current run, since
they name its track ids.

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
from patriot.board.corrections import CorrectionRefused, audit_entry, check_pose_on_deck, known_class
from patriot.board.danger import alert_ends, alert_transitions, danger_picture
from patriot.board.hub import Hub
from patriot.board.log_records import UNREGISTERED, Event, Run, RunConflict, new_run_id
from patriot.board.schemas import (
    CorrectionIn,
    HealthIn,
    LabelIn,
    MarkersIn,
    MergeIn,
    MoveIn,
    PlaceIn,
    PosesIn,
    RemoveIn,
    UndoIn,
)
from patriot.board.state import (
    EQUIPMENT_SIZES,
    PERSON_CLASSES,
    STALE_AFTER_S,
    STATE_VERSION,
    BoardState,
    CameraHealthMessage,
    feed_json,
    landing_area,
    snapshot,
)
from patriot.board.store import EventStore

__all__ = ["BoardService", "CorrectionRefused", "OutOfOrder", "RunConflict", "UnknownAsset", "UnknownRun"]


class UnknownAsset(KeyError):
    """An operator action names an id the current run has never seen."""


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
        another start time it is a :class:`RunConflict`."""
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
            t = self._state.t if self._state.t is not None else 0.0
            return self._commit(kind, {"id": asset_id, **fields}, t, self._current)

    # -- corrections ----------------------------------------------------------------------------

    def correct(self, action: str, body: CorrectionIn, client: str) -> dict[str, Any]:
        """Log and apply one operator correction (``place``, ``move``, ``remove``, ``merge``,
        ``undo``; :mod:`patriot.board.corrections`) to the current run, made by ``body.operator``
        (else ``client``, the address it came from); returns it as ``GET .../corrections`` lists it.
        A correction the board cannot take is a :class:`CorrectionRefused` (404, 409 or 422)."""
        planners = {
            "place": self._plan_place,
            "move": self._plan_move,
            "remove": self._plan_remove,
            "merge": self._plan_merge,
            "undo": self._plan_undo,
        }
        with self._lock:
            status = self._correctable(body.run)
            payload = {"action": action, "who": body.operator or client, "id": None, "merged_id": None}
            payload |= {"undoes": None, "before": None, "after": None}
            payload.update(planners[action](body))
            t = self._state.t if self._state.t is not None else 0.0
            seq = self._commit("correction", payload, t, status)
            status.last_correction = seq
            return _correction_json(
                Event(seq, t, status.last_wall or 0.0, "correction", payload), status.run.id
            )

    def corrections(self, run_id: str | None = None, after_seq: int = 0) -> dict[str, Any]:
        """Run ``run_id``'s corrections (default: the current run's) after ``after_seq``, with the
        seq of its newest (``GET /api/runs/{run}/corrections``)."""
        with self._lock:
            status = self._current if run_id is None else self._runs.get(run_id)
            if status is None:
                raise (
                    UnknownRun(run_id)
                    if run_id is not None
                    else CorrectionRefused(409, "no run on the board")
                )
        events = self.store.corrections(status.run.key)
        undone_by = {e.payload["undoes"]: e.seq for e in events if e.payload["action"] == "undo"}
        return {
            "run": status.run.id,
            "last": events[-1].seq if events else 0,
            "corrections": [
                _correction_json(e, status.run.id, undone_by.get(e.seq)) for e in events if e.seq > after_seq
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

    def _shown(self, asset_id: str) -> dict[str, Any]:
        """The asset as the current picture shows it, as the audit keeps it; 404 for an id never on
        the board in this run, 409 for one not shown now."""
        state = self._state
        if asset_id not in state.known_ids:
            raise UnknownAsset(asset_id)
        asset = state.shown_asset(asset_id)
        if asset is None:
            hiding = state.corrections.hidden.get(asset_id)
            why = "is not on the deck now"
            if hiding is not None:
                why = f"is hidden by correction {hiding} (undo it to show the asset again)"
            raise CorrectionRefused(409, f"asset {asset_id!r} {why}")
        label = state.labels.get(asset_id, {})
        labels = {key: label.get(key, "") for key in ("side_number", "squadron")}
        return audit_entry({**asset, "class": asset["class_name"], **labels})

    def _plan_place(self, body: PlaceIn) -> dict[str, Any]:
        known_class(body.class_name, PERSON_CLASSES, set(EQUIPMENT_SIZES))
        check_pose_on_deck(self.deck, body.x, body.y)
        known = self._state.known_ids
        asset_id = body.id or next(f"OP{n}" for n in range(1, len(known) + 2) if f"OP{n}" not in known)
        if asset_id in known:
            raise CorrectionRefused(409, f"asset {asset_id!r} has already been on the board in this run")
        after = {"id": asset_id, "class": body.class_name, "x": body.x, "y": body.y}
        after |= {"yaw_deg": body.yaw_deg, "side_number": body.side_number}
        return {"id": asset_id, "after": after}

    def _plan_move(self, body: MoveIn) -> dict[str, Any]:
        asset = self._shown(body.id)
        check_pose_on_deck(self.deck, body.x, body.y)
        yaw = body.yaw_deg if body.yaw_deg is not None else asset["yaw_deg"]
        before = {key: asset[key] for key in ("x", "y", "yaw_deg")}
        return {"id": body.id, "before": before, "after": {"x": body.x, "y": body.y, "yaw_deg": yaw}}

    def _plan_remove(self, body: RemoveIn) -> dict[str, Any]:
        return {"id": body.id, "before": self._shown(body.id)}

    def _plan_merge(self, body: MergeIn) -> dict[str, Any]:
        first, second = (self._shown(asset_id) for asset_id in body.ids)
        seen = self._state.first_seen
        kept, merged = sorted((first, second), key=lambda a: (seen.get(a["id"], 0.0), a["id"]))
        label = {key: kept[key] or merged[key] for key in ("side_number", "squadron")}
        return {
            "id": kept["id"],
            "merged_id": merged["id"],
            "before": {"kept": kept, "merged": merged},
            "after": {"id": kept["id"], **label},
        }

    def _plan_undo(self, body: UndoIn) -> dict[str, Any]:
        layer = self._state.corrections
        run = self._current.run.id
        target = body.seq if body.seq is not None else layer.newest_active()
        if target is None:
            raise CorrectionRefused(409, f"nothing to undo in run {run}")
        if target in layer.undone:
            raise CorrectionRefused(
                409, f"correction {target} was already undone (by {layer.undone[target]})"
            )
        if target not in layer.active:
            raise CorrectionRefused(404, f"no correction {target} in run {run}")
        done = layer.active[target]
        return {
            "id": done["id"],
            "merged_id": done.get("merged_id"),
            "undoes": target,
            "before": done.get("after"),
            "after": done.get("before"),
        }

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
        t = self._state.t if self._state.t is not None else 0.0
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
            t = self._state.t if self._state.t is not None else 0.0
            return self._commit("danger", {"setting": setting, "value": value, "who": who}, t, self._current)

    def alerts(self, run_id: str | None = None, after_seq: int = 0) -> dict[str, Any]:
        """Run ``run_id``'s (default: the current run's) alert events after ``after_seq`` and,
        for the current run, the alerts open now (``GET /api/alerts``)."""
        with self._lock:
            status = self._current if run_id is None else self._runs.get(run_id)
            if status is None:
                if run_id is not None:
                    raise UnknownRun(run_id)
                return {"run": None, "last": 0, "active": [], "events": []}
            active = self._picture["danger"]["alerts"] if status is self._current else []
        events = self.store.alerts(status.run.key)
        return {
            "run": status.run.id,
            "last": events[-1].seq if events else 0,
            "active": active,
            "events": [_alert_event_json(e) for e in events if e.seq > after_seq],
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
            status = self._current if run_id is None else self._runs.get(run_id)
            if status is None:
                if run_id is not None:
                    raise UnknownRun(run_id)
                return self._render(BoardState(), None, at_t=t)
        target = self.store.last_seq_at(status.run.key, t)
        start = self._resume(status.run.key, target) if target else BoardState()
        for event in self.store.events(status.run.key, after_seq=start.seq, until_seq=target):
            start.apply(event)
        with self._lock:
            return self._render(start, status, at_t=t)


def _correction_json(event: Event, run_id: str, undone_by: int | None = None) -> dict[str, Any]:
    """A correction event as ``GET /api/runs/{run}/corrections`` lists it (``CorrectionOut``)."""
    payload = event.payload
    return {
        "seq": event.seq,
        "run": run_id,
        "t": event.t,
        "wall": event.wall,
        "action": payload["action"],
        "who": payload["who"],
        "id": payload.get("id"),
        "merged_id": payload.get("merged_id"),
        "undoes": payload.get("undoes"),
        "before": payload.get("before"),
        "after": payload.get("after"),
        "undone_by": undone_by,
    }


def _alert_event_json(event: Event) -> dict[str, Any]:
    """An alert event as ``GET /api/alerts`` lists it (``AlertEventOut``)."""
    payload = event.payload
    fields = ("action", "key", "kind", "area", "source", "source_class", "person", "role", "x", "y")
    return {
        "seq": event.seq,
        "t": event.t,
        "wall": event.wall,
        **{name: payload.get(name) for name in fields},
        "depth_m": payload.get("depth_m"),
        "reason": payload.get("reason"),
        "started_seq": payload.get("started_seq"),
    }
