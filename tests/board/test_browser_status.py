"""The deck status in a real browser (Debian's headless Chromium through Playwright): NO DATA
before the first record, DECK CLEAR while records come, STALE when they stop."""

from __future__ import annotations

import httpx
import pytest

from tests.board.conftest import TOKEN, BoardProcess, pose, record
from tests.board.test_browser import CHROMIUM, CHROMIUM_ARGS

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian's chromium at /usr/bin/chromium"),
]
HEADERS = {"Authorization": f"Bearer {TOKEN}"}
# the page calls the feed stale after 3 s without a record and checks once a second: 10 s is
# ample on a loaded machine and bounds every wait below
WAIT_MS = 10_000


def _alert_is(page, text: str) -> None:
    page.wait_for_function(
        "(text) => document.getElementById('deck-alert').textContent === text", arg=text, timeout=WAIT_MS
    )


def test_no_data_then_clear_then_stale_then_a_new_run_has_no_data(tmp_path):
    from playwright.sync_api import sync_playwright

    board = BoardProcess(tmp_path / "board.sqlite3")
    post = lambda path, body: httpx.post(board.url + path, json=body, headers=HEADERS).raise_for_status()  # noqa: E731
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
            try:
                page = browser.new_page(viewport={"width": 1600, "height": 900})
                errors: list[str] = []
                page.on("pageerror", lambda exc: errors.append(str(exc)))
                page.goto(board.url + "/")
                page.wait_for_function(
                    "() => document.getElementById('connection').textContent === 'FEED LIVE'"
                )
                _alert_is(page, "NO DATA")
                assert page.text_content("#foul") == "NO DATA — NO POSES RECEIVED YET"

                post("/api/poses", record(0, 0.0, pose("AC101", 280.0, -5.0, 0.0)))
                _alert_is(page, "DECK CLEAR")
                assert page.text_content("#foul") == "DECK CLEAR — LANDING AREA OPEN"

                _alert_is(page, "STALE")  # no record for 3 s
                assert page.text_content("#foul").startswith("STALE — NO POSES FOR")
                assert "feed-stale" in page.get_attribute("body", "class")

                page.reload()  # a page opened after the feed stopped is stale at once
                page.wait_for_selector('#asset-layer g.asset[data-id="AC101"]')
                assert page.text_content("#deck-alert") == "STALE"

                post("/api/poses", record(1, 0.1, pose("AC101", 281.0, -5.0, 0.0)))
                _alert_is(page, "DECK CLEAR")

                post("/api/runs", {"id": "20250301T101500Z-second", "started_wall": 1.74e9})
                _alert_is(page, "NO DATA")  # a new run: nothing known yet
                page.wait_for_selector('#asset-layer g.asset[data-id="AC101"]', state="detached")
                assert not errors, errors
            finally:
                browser.close()
    finally:
        board.kill()
