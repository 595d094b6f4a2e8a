"""Board fixtures: an in-process app with FastAPI's test client, a real `patriot board` process,
and a page of Debian's headless Chromium driven by Playwright."""

from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient

from patriot.board.app import create_app
from patriot.board.service import BoardService
from patriot.board.store import EventStore
from patriot.evaluation.coverage import rig_coverage, summarise
from patriot.evaluation.coverage_file import coverage_file, write_coverage_file

TOKEN = "test-token-9f2c"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
RECEIVE_TIMEOUT_S = 10.0  # a push the board owes arrives in milliseconds, on a loaded machine within 1 s
STATE_WAIT_S = 10.0  # a write shows in /api/state in milliseconds; 10 s bounds each wait on a loaded machine

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
VIEWPORT = {"width": 1600, "height": 900}
# Where the SVG draws an asset: its group's transform, and its silhouette's box on screen vs the
# screen position of its deck point (through the SVG's own screen transform).
PLACEMENT_JS = """
(id) => {
  const group = document.querySelector(`#asset-layer g.asset[data-id="${id}"]`);
  const m = group.transform.baseVal.consolidate().matrix;
  const svg = document.getElementById("deck");
  const ctm = svg.getScreenCTM();
  const p = svg.createSVGPoint();
  p.x = m.e; p.y = m.f;
  const screen = p.matrixTransform(ctm);
  const box = group.querySelector(".body").getBoundingClientRect();
  return {e: m.e, f: m.f, a: m.a, b: m.b, pxPerMetre: ctm.a, screenX: screen.x, screenY: screen.y,
          boxX: box.x + box.width / 2, boxY: box.y + box.height / 2, boxW: box.width, boxH: box.height,
          cls: group.getAttribute("class")};
}
"""
#: The marks of a module of real-browser tests: ``pytestmark = NEEDS_CHROMIUM``.
NEEDS_CHROMIUM = [
    pytest.mark.browser,
    pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian's chromium at /usr/bin/chromium"),
]


def receive_json(ws: Any, timeout_s: float = RECEIVE_TIMEOUT_S) -> Any:
    """The next JSON message on a test client WebSocket, or a test failure after ``timeout_s``:
    the test client's own ``receive_json`` waits for ever for a message that never comes. The
    wait runs on a daemon thread, which the test client's closing socket ends."""
    box: queue.Queue[tuple[bool, Any]] = queue.Queue()

    def wait() -> None:
        try:
            box.put((True, ws.receive_json()))
        except BaseException as exc:  # a closed socket: re-raised on the test's thread
            box.put((False, exc))

    threading.Thread(target=wait, daemon=True).start()
    try:
        ok, value = box.get(timeout=timeout_s)
    except queue.Empty:
        pytest.fail(f"no WebSocket message within {timeout_s:g} s")
    if not ok:
        raise value
    return value


def pose(asset_id: str, x: float, y: float, yaw: float | None = 0.0, cls: str = "fa18", **extra) -> dict:
    return {"id": asset_id, "class": cls, "x": x, "y": y, "yaw_deg": yaw, "confidence": 0.9, **extra}


def record(frame: int, t: float, *assets: dict, camera: str | None = None) -> dict:
    return {"frame": frame, "t": t, "camera": camera, "assets": list(assets)}


@pytest.fixture(scope="session")
def coverage_path(tmp_path_factory, rig, deck) -> Path:
    """A small coverage.json of the island rig: 3 m cells (111 × 26), written once for every test
    that reads it."""
    coverage = rig_coverage(rig, deck, cell_m=3.0)
    path = tmp_path_factory.mktemp("coverage") / "coverage.json"
    write_coverage_file(
        path, coverage_file(coverage, summarise(coverage, deck), deck=deck.name, rig="island")
    )
    return path


def old_log_schema(version: int, kinds: tuple[str, ...]) -> str:
    """The SQL of an older board's empty log (schema ``version``, 2 or 3: events with a run and a
    codec but no blocks, runs, no indexes) whose events CHECK names only ``kinds``."""
    named = ", ".join(f"'{kind}'" for kind in kinds)
    return f"""
CREATE TABLE events (seq INTEGER PRIMARY KEY AUTOINCREMENT, t REAL NOT NULL, wall REAL NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ({named})), payload BLOB NOT NULL,
    run INTEGER NOT NULL, codec INTEGER NOT NULL DEFAULT 0);
CREATE TABLE runs (key INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT NOT NULL UNIQUE,
    started_wall REAL NOT NULL, registered_wall REAL NOT NULL, source TEXT NOT NULL DEFAULT '');
PRAGMA user_version = {version};
"""


@pytest.fixture
def db_path(tmp_path: Path) -> Path:
    return tmp_path / "board.sqlite3"


@pytest.fixture
def service(db_path: Path, deck) -> Iterator[BoardService]:
    board = BoardService(EventStore(db_path), deck=deck)
    yield board
    board.store.close()


@pytest.fixture
def client(service: BoardService) -> Iterator[TestClient]:
    """The test client entered as a context manager: one event loop for HTTP and WebSockets."""
    with TestClient(create_app(service, TOKEN)) as test_client:
        yield test_client


class BoardProcess:
    """`python -m patriot board` in a subprocess on a free port (``--port 0``, URL read from stdout)."""

    def __init__(
        self, db: Path, *extra_args: str, token: str | None = TOKEN, env_token: str | None = None
    ) -> None:
        args = [sys.executable, "-m", "patriot", "board", "--db", str(db), "--port", "0", *extra_args]
        if token is not None:
            args += ["--token", token]
        env = {k: v for k, v in os.environ.items() if k != "PATRIOT_BOARD_TOKEN"}
        if env_token is not None:
            env["PATRIOT_BOARD_TOKEN"] = env_token
        self.proc = subprocess.Popen(
            args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True
        )
        self._lines: queue.Queue[str] = queue.Queue()
        self._errors: list[str] = []  # stderr, drained so a chatty board never blocks on a full pipe
        self._pump_thread = threading.Thread(target=self._pump, daemon=True)
        self._pump_thread.start()
        self._error_thread = threading.Thread(
            target=lambda: self._errors.extend(self.proc.stderr), daemon=True
        )
        self._error_thread.start()
        first = self.read_line(timeout_s=30.0)
        match = re.search(r"(http://127\.0\.0\.1:\d+)/", first)
        if match is None:
            self.kill()
            raise RuntimeError(f"board did not start: {first!r} {self.stderr_text[-2000:]}")
        self.url = match.group(1)

    @property
    def stderr_text(self) -> str:
        """What the board wrote on stderr so far (all of it once :meth:`kill` returned)."""
        return "".join(self._errors)

    def read_line(self, timeout_s: float = 10.0) -> str:
        """The next line the board printed, or "" if none came within ``timeout_s``."""
        try:
            return self._lines.get(timeout=timeout_s)
        except queue.Empty:
            return ""

    def post(self, path: str, body: dict) -> httpx.Response:
        """``POST`` a JSON ``body`` to ``path`` with the test token; an HTTP error raises."""
        reply = httpx.post(self.url + path, json=body, headers=AUTH)
        reply.raise_for_status()
        return reply

    def wait_state(self, check: Callable[[dict], bool], what: str, timeout_s: float = STATE_WAIT_S) -> dict:
        """The first ``/api/state`` for which ``check`` holds, polled; a test failure naming
        ``what`` when none does within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        state: dict = {}
        while time.monotonic() < deadline:
            state = httpx.get(self.url + "/api/state").json()
            if check(state):
                return state
            time.sleep(0.05)
        pytest.fail(f"the board never showed {what}: {state.get('assets')}")

    def _pump(self) -> None:
        for line in self.proc.stdout:
            self._lines.put(line)

    def kill(self) -> None:
        """SIGKILL: no clean shutdown, no chance to flush anything."""
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=10)
        self._pump_thread.join(timeout=5)
        self._error_thread.join(timeout=5)
        for stream in (self.proc.stdout, self.proc.stderr):
            stream.close()


@pytest.fixture(scope="module")
def board_process(tmp_path_factory: pytest.TempPathFactory) -> Iterator[BoardProcess]:
    """One live board per test module (starting one costs about two seconds)."""
    process = BoardProcess(tmp_path_factory.mktemp("board") / "live.sqlite3")
    yield process
    process.kill()


@pytest.fixture
def fresh_board(tmp_path: Path) -> Iterator[BoardProcess]:
    """A live board of the test's own, on an empty log in its tmp dir, killed after it."""
    process = BoardProcess(tmp_path / "board.sqlite3")
    yield process
    process.kill()


@dataclass
class BrowserPage:
    """A Playwright ``page`` of headless Chromium and ``errors``: each uncaught exception its
    scripts have raised so far, as text."""

    page: Any
    errors: list[str]


@pytest.fixture
def browser_page() -> Iterator[BrowserPage]:
    """A blank 1600 × 900 page of Debian's headless Chromium (through Playwright), closed with its
    browser after the test."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport=VIEWPORT)
            errors: list[str] = []
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            yield BrowserPage(page, errors)
        finally:
            browser.close()
