"""People and vehicles on the page (Debian's headless Chromium through Playwright): a person's dot
in its jersey's colour, one with an unknown role in the crew colour, a vehicle without a measured
heading drawn without its heading mark, and a coasting person faded as a coasting aircraft is."""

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
WAIT_MS = 10_000  # a push reaches the page in milliseconds; 10 s bounds the wait on a loaded machine

STYLE_JS = """
(id) => {
  const group = document.querySelector(`#asset-layer g.asset[data-id="${id}"]`);
  const heading = group.querySelector(".heading");
  return {cls: group.getAttribute("class"),
          fill: getComputedStyle(group.querySelector(".body")).fill,
          heading: heading ? getComputedStyle(heading).display : null};
}
"""


def test_people_in_role_colours_and_vehicles_without_a_heading(tmp_path):
    from playwright.sync_api import sync_playwright

    board = BoardProcess(tmp_path / "board.sqlite3")
    post = lambda body: httpx.post(board.url + "/api/poses", json=body, headers=HEADERS).raise_for_status()  # noqa: E731
    people = [
        pose("T1", 250.0, 4.0, None, "person", role="yellow", state="confirmed"),
        pose("T2", 255.0, 8.0, None, "person", role="unknown", state="confirmed"),
        pose("T3", 240.0, -5.0, None, "person", role="purple", state="coasting", predicted=True),
    ]
    vehicles = [
        pose("T4", 230.0, -12.0, None, "tractor", state="confirmed"),
        pose("T5", 220.0, -12.0, 30.0, "tractor", state="confirmed"),
    ]
    try:
        post(record(0, 0.0, *people, *vehicles))
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
            try:
                page = browser.new_page(viewport={"width": 1600, "height": 900})
                errors: list[str] = []
                page.on("pageerror", lambda exc: errors.append(str(exc)))
                page.goto(board.url + "/")
                page.wait_for_selector('#asset-layer g.asset[data-id="T5"]', timeout=WAIT_MS)
                style = {i: page.evaluate(STYLE_JS, i) for i in ("T1", "T2", "T3", "T4", "T5")}
            finally:
                browser.close()
    finally:
        board.kill()
    assert errors == []
    # board.css's jersey colours, as the browser computes them
    assert style["T1"]["fill"] == "rgb(242, 210, 27)" and "role-yellow" in style["T1"]["cls"]
    crew = style["T2"]["fill"]  # unknown role: the crew colour (--person)
    assert crew == "rgb(60, 200, 255)" and "role-" not in style["T2"]["cls"]
    # coasting: drawn as a coasting aircraft is, the role colour giving way to the stale fill
    assert "stale" in style["T3"]["cls"] and "stale" not in style["T1"]["cls"]
    assert style["T3"]["fill"] == "rgba(223, 230, 236, 0.25)"
    assert style["T4"]["heading"] == "none" and "no-heading" in style["T4"]["cls"]
    assert style["T5"]["heading"] != "none"
