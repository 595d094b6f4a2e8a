"""The live loop's records posted to a board from a thread of their own, so the loop never waits
for the board: a post (an HTTP round trip and the board's commit, tens of milliseconds) would
otherwise add to every step's latency, and a slow or unreachable board would stall the loop.

Records are posted in the order they were made (the board refuses a record older than its run's
latest). When the board falls behind by ``max_pending`` records, the oldest waiting one is dropped
(the board shows the newest picture; the poses file keeps every record) and counted. A failed post
is counted and reported on stderr once a minute at most; the run goes on.
"""

from __future__ import annotations

import collections
import sys
import threading
import time
from typing import Any

from patriot.board.client import BoardClient
from patriot.errors import PatriotError


class BoardFeed:
    """Posts records to the board at ``url`` as one run of its own (registered at once, or with
    the first record the board takes). ``post`` returns at once; ``close`` sends what is left."""

    def __init__(self, url: str, token: str, source: str = "patriot live", max_pending: int = 50) -> None:
        self.client = BoardClient(url, token)
        self.failures = 0
        self.dropped = 0
        self._max_pending = max_pending
        self._pending: collections.deque[dict[str, Any]] = collections.deque()
        self._wake = threading.Condition()
        self._closing = False
        self._busy = False
        self._last_report = -1e9
        self._guarded(lambda: self.client.start_run(source))
        self._thread = threading.Thread(target=self._send, name="board-feed", daemon=True)
        self._thread.start()

    @property
    def run(self) -> str | None:
        return self.client.run

    def post(self, record: dict[str, Any]) -> None:
        """Queue one poses record (SPEC 3) for the board; never blocks."""
        with self._wake:
            if len(self._pending) >= self._max_pending:
                self._pending.popleft()
                self.dropped += 1
            self._pending.append(record)
            self._wake.notify()

    def close(self, timeout_s: float = 10.0) -> None:
        """Send the records still waiting (for at most ``timeout_s``), then stop the thread."""
        with self._wake:
            self._closing = True
            self._wake.notify()
        self._thread.join(timeout_s)
        with self._wake:
            self.dropped += len(self._pending)
            self._pending.clear()

    def idle(self) -> bool:
        """Nothing waiting and nothing being sent."""
        with self._wake:
            return not self._pending and not self._busy

    def _send(self) -> None:
        while True:
            with self._wake:
                while not self._pending and not self._closing:
                    self._wake.wait()
                if not self._pending:
                    return
                record = self._pending.popleft()
                self._busy = True
            self._guarded(lambda record=record: self.client.post_poses(record))
            with self._wake:
                self._busy = False

    def _guarded(self, action) -> None:
        try:
            action()
        except PatriotError as exc:
            self.failures += 1
            now = time.monotonic()
            if now - self._last_report > 60:
                print(f"patriot live: warning: {exc} (the poses file keeps every record)", file=sys.stderr)
                self._last_report = now
