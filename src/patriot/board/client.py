"""Posting poses to a running board over HTTP (``patriot track --board URL --board-token TOKEN``).

A feed starts its own run on the board (:meth:`BoardClient.start_run`: a new run id and its start
time, registered with ``POST /api/runs``) and then posts each record into it
(``POST /api/runs/{run}/poses``), so a second feed into the same board never mixes with the first's
history. Without a run, records go to ``POST /api/poses`` (the board files them under an
unregistered run). :class:`CorrectionFeed` brings the operators' corrections of the run back to
the feed's tracker.

>>> board = BoardClient("http://127.0.0.1:8000", token="...")   # doctest: +SKIP
>>> board.start_run("patriot track")   # doctest: +SKIP
'20250301T101500Z-3fa2c1'
>>> board.post_poses({"frame": 0, "t": 0.0, "camera": None, "assets": []})   # doctest: +SKIP
"""

from __future__ import annotations

import subprocess
import sys
import time
from types import TracebackType
from typing import Any, Protocol

import httpx

from patriot.board.log_records import new_run_id
from patriot.board.tokens import TOKEN_ENV
from patriot.errors import PatriotError
from patriot.tracking.corrections import Correction


class BoardClient:
    """A connection to one board at ``url`` (e.g. ``http://127.0.0.1:8000``) writing with ``token``.

    Every failure is a one-line :class:`PatriotError`: board unreachable, token missing or rejected,
    record rejected (with the board's reason). ``run``: the id of the run records go to, once
    :meth:`start_run` has made one (None: records are posted without a run).
    """

    def __init__(self, url: str, token: str, timeout_s: float = 5.0) -> None:
        if not url.startswith(("http://", "https://")):
            raise PatriotError(f"board URL {url!r} must start with http:// or https://")
        if not token:
            raise PatriotError(
                f"board {url}: a token is needed to post (--board-token, --board-token-file or ${TOKEN_ENV})"
            )
        self.url = url.rstrip("/")
        self._http = httpx.Client(
            base_url=self.url, timeout=timeout_s, headers={"Authorization": f"Bearer {token}"}
        )
        self.run: str | None = None
        self._started_wall = 0.0
        self._source = ""
        self._registered = False

    def start_run(self, source: str, started_wall: float | None = None) -> str:
        """Make a new run (id and start time, Unix s: default now) for the records to come and
        register it with the board; returns its id. When the board cannot be reached the error is
        raised and the run stays pending: the next :meth:`post_poses` registers it first."""
        self._started_wall = time.time() if started_wall is None else started_wall
        self.run = new_run_id(self._started_wall)
        self._source = source
        self._registered = False
        self._register()
        return self.run

    def _register(self) -> None:
        body = {"id": self.run, "started_wall": self._started_wall, "source": self._source}
        self._post("/api/runs", body)
        self._registered = True

    def post_poses(self, record: dict[str, Any]) -> dict[str, Any]:
        """POST one poses record (SPEC 3) into this client's run (``/api/runs/{run}/poses``; without
        a run, ``/api/poses``); returns the board's reply once it committed it (``seq`` and
        ``corrections_seq``, the run's newest correction)."""
        if self.run is None:
            return self._post("/api/poses", record)
        if not self._registered:
            self._register()
        return self._post(f"/api/runs/{self.run}/poses", record)

    @property
    def registered(self) -> bool:
        """The run is registered with the board (records and health messages can go into it)."""
        return self.run is not None and self._registered

    def post_health(self, report: dict[str, Any], run: str | None = None) -> dict[str, Any]:
        """POST one camera-health message (:class:`patriot.board.schemas.HealthIn`) into run
        ``run`` (default this client's; ``/api/runs/{run}/health``); returns the board's reply
        (``shown``: whether the run is the one the board shows)."""
        run = run or self.run
        if run is None:
            raise PatriotError(f"board {self.url}: a camera-health message needs a registered run")
        return self._post(f"/api/runs/{run}/health", report)

    def corrections(self, after_seq: int = 0) -> list[Correction]:
        """The operators' corrections of this client's run after ``after_seq``, oldest first."""
        if self.run is None:
            return []
        reply = self._send("GET", f"/api/runs/{self.run}/corrections", None, {"after": after_seq}).json()
        return [Correction.from_json(item) for item in reply["corrections"]]

    def set_label(self, asset_id: str, side_number: str | None = None, squadron: str | None = None) -> None:
        """Attach a side number and/or squadron to track ``asset_id``."""
        body = {k: v for k, v in {"side_number": side_number, "squadron": squadron}.items() if v is not None}
        self._post(f"/api/assets/{asset_id}/label", body)

    def state(self) -> dict[str, Any]:
        """The board's current picture (``GET /api/state``)."""
        return self._send("GET", "/api/state", None).json()

    def _post(self, path: str, body: dict[str, Any]) -> dict[str, Any]:
        response = self._send("POST", path, body)
        return response.json() if response.content else {}

    def _send(
        self, method: str, path: str, body: dict[str, Any] | None, params: dict[str, Any] | None = None
    ) -> httpx.Response:
        try:
            response = self._http.request(method, path, json=body, params=params)
        except httpx.TransportError as exc:
            raise PatriotError(f"board {self.url}: unreachable ({type(exc).__name__}: {exc})") from None
        except (TypeError, ValueError) as exc:
            raise PatriotError(f"board {self.url}: record is not JSON-serialisable ({exc})") from None
        if response.status_code in (401, 403):
            raise PatriotError(f"board {self.url}: token rejected (HTTP {response.status_code})")
        if response.status_code >= 400:
            raise PatriotError(f"board {self.url}{path}: HTTP {response.status_code}: {_reason(response)}")
        return response

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> BoardClient:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, traceback: TracebackType | None
    ) -> None:
        self.close()


class CorrectionTaker(Protocol):
    """What takes the board's corrections: :class:`patriot.tracking.tracker.DeckTracker`."""

    def apply_correction(self, correction: Correction, t: float) -> bool: ...


class CorrectionFeed:
    """A feed's records to the board and the board's corrections back to the feed's tracker.

    Each record goes out with ``corrections_seq``: the newest correction the tracker had taken
    when the record was made (the board shows an operator's correction until a record answers
    it). When the board's reply names a newer correction, the new ones are fetched
    (``GET /api/runs/{run}/corrections?after=SEQ``) and applied to ``tracker`` at the record's
    time, so the next record is made with them; a feed without a run takes none.
    """

    def __init__(self, client: BoardClient, tracker: CorrectionTaker, verb: str = "patriot") -> None:
        self.client = client
        self.tracker = tracker
        self.taken = 0
        self._verb = verb

    def post(self, record: dict[str, Any]) -> list[Correction]:
        """Post ``record`` (a poses record's JSON); returns the corrections it brought back."""
        reply = self.client.post_poses({**record, "corrections_seq": self.taken})
        if self.client.run is None or int(reply.get("corrections_seq") or 0) <= self.taken:
            return []
        new = self.client.corrections(self.taken)
        self.taken = apply_corrections(self.tracker, new, float(record["t"]), self._verb) or self.taken
        return new


def apply_corrections(tracker: CorrectionTaker, corrections: list[Correction], t: float, verb: str) -> int:
    """Apply ``corrections`` (oldest first) to ``tracker`` at time ``t`` [s], saying each on stderr
    (``verb: board correction …``); returns the newest one's sequence number (0: none)."""
    for correction in corrections:
        applied = tracker.apply_correction(correction, t)
        target = correction.asset_id if correction.action != "undo" else f"correction {correction.undoes}"
        outcome = "applied" if applied else "names no track here"
        print(
            f"{verb}: board correction {correction.seq} ({correction.action} {target}): {outcome}",
            file=sys.stderr,
        )
    return corrections[-1].seq if corrections else 0


def _reason(response: httpx.Response) -> str:
    """The first validation problem (field path and message) or the board's detail text."""
    try:
        detail = response.json().get("detail")
    except ValueError:
        return response.text[:200]
    if isinstance(detail, list) and detail:
        first = detail[0]
        where = ".".join(str(part) for part in first.get("loc", ()) if part != "body")
        return f"{where}: {first.get('msg')}" if where else str(first.get("msg"))
    return str(detail)


def wait_for_board(url: str, process: subprocess.Popen | None = None, timeout_s: float = 60.0) -> None:
    """Return once the board at ``url`` answers ``GET /api/state``; a board ``process`` that exits
    first, or no answer within ``timeout_s``, is a one-line :class:`PatriotError`."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process is not None and process.poll() is not None:
            raise PatriotError(
                f"the board at {url} exited at start (code {process.returncode}); is its port free?"
            )
        try:
            if httpx.get(f"{url}/api/state", timeout=1.0).status_code == 200:
                return
        except httpx.TransportError:
            pass
        time.sleep(0.3)
    raise PatriotError(f"the board at {url} did not answer within {timeout_s:.0f} s")
