"""The COVERAGE layer in a real browser (Debian's headless Chromium through Playwright): the toggle
draws every deck cell in its legend's colour for the count the coverage file gives, under the
assets, and a camera the live feed reports stale is taken out of the drawn counts."""

from __future__ import annotations

import json
import time

import numpy as np

from tests.board.conftest import NEEDS_CHROMIUM, BoardProcess, pose
from tests.board.test_feed import live_record

pytestmark = NEEDS_CHROMIUM
WAIT_MS = 10_000  # a push reaches the page in milliseconds; 10 s bounds the wait on a loaded machine
CLEAR = 3  # the code of a cell drawn clear (3+ cameras, or off the deck)
STALE = "fixed_aft"

# The drawn image read back pixel by pixel (one pixel per cell, top row = highest y), each pixel
# coded by the legend swatch of the same colour (count 0, 1, 2; 3 = transparent, as the 3+
# swatch), -1 for a colour no swatch has; and where the image lies in the SVG.
DRAWN_JS = """
async () => {
  const image = document.querySelector("#coverage-layer image.coverage-cells");
  const img = new Image();
  img.src = image.getAttribute("href");
  await img.decode();
  const canvas = document.createElement("canvas");
  canvas.width = img.naturalWidth; canvas.height = img.naturalHeight;
  const context = canvas.getContext("2d");
  context.drawImage(img, 0, 0);
  const data = context.getImageData(0, 0, canvas.width, canvas.height).data;
  const swatches = {};
  for (const li of document.querySelectorAll("#coverage-rows li")) {
    const colour = getComputedStyle(li.querySelector(".swatch")).backgroundColor.match(/[\\d.]+/g).map(Number);
    if (colour.length === 4 && colour[3] === 0) continue;  // the clear swatch
    swatches[colour.slice(0, 3).join(",")] = Number(li.dataset.count);
  }
  const codes = [];
  for (let p = 0; p < data.length; p += 4) {
    const key = `${data[p]},${data[p + 1]},${data[p + 2]}`;
    codes.push(data[p + 3] === 0 ? 3 : data[p + 3] === 255 && key in swatches ? swatches[key] : -1);
  }
  const svg = document.getElementById("deck");
  const order = [...svg.children].map((el) => el.id).filter((id) => id);
  return {width: canvas.width, height: canvas.height, codes, stale: image.dataset.stale,
          place: ["x", "y", "width", "height"].map((k) => Number(image.getAttribute(k))), order,
          legend: [...document.querySelectorAll("#coverage-rows li")].map((li) => li.textContent),
          note: document.getElementById("coverage-note").hidden ? null : document.getElementById("coverage-note").textContent};
}
"""


def _expected(data: dict, without: str | None = None) -> np.ndarray:
    """The code of each drawn pixel from the file's own grids: top row = the file's last row."""
    bit = 0 if without is None else 1 << [c["name"] for c in data["cameras"]].index(without)
    rows = [
        [CLEAR if mask is None else min(bin(mask & ~bit).count("1"), CLEAR) for mask in row]
        for row in data["seen_by"]
    ]
    return np.flipud(np.array(rows))


def _legend(data: dict, codes: np.ndarray) -> list[str]:
    cell = data["grid"]["cell_m"] ** 2
    on_deck = np.flipud(np.array([[c is not None for c in row] for row in data["count"]]))
    areas = [np.sum(codes[on_deck] == n) * cell for n in range(4)]
    names = ["0 BLIND", "1 CAMERA", "2 CAMERAS", "3+ CAMERAS"]
    return [f"{name}{area:,.0f} m²" for name, area in zip(names, areas, strict=True)]


def _live(frame: int, data: dict, stale: tuple[str, ...]) -> dict:
    names = tuple(c["name"] for c in data["cameras"])
    return live_record(frame, frame * 0.2, time.time() - 0.3, stale, names, asset=pose("AC101", 150.0, 0.0))


def test_the_toggle_draws_the_counts_and_a_stale_camera_takes_its_cells_away(
    tmp_path, coverage_path, browser_page
):
    data = json.loads(coverage_path.read_text())
    grid = data["grid"]
    board = BoardProcess(tmp_path / "board.sqlite3", "--coverage", str(coverage_path))
    page = browser_page.page
    try:
        board.post("/api/poses", _live(0, data, stale=()))
        page.goto(board.url + "/")
        page.wait_for_selector('#asset-layer g.asset[data-id="AC101"]', timeout=WAIT_MS)
        page.wait_for_selector("#coverage-toggle", state="visible", timeout=WAIT_MS)
        assert page.is_hidden("#coverage-legend") and page.locator("#coverage-layer image").count() == 0
        page.click("#coverage-toggle")
        page.wait_for_selector('#coverage-layer image.coverage-cells[data-stale=""]', timeout=WAIT_MS)
        full = page.evaluate(DRAWN_JS)
        assert page.is_visible("#coverage-legend")
        board.post("/api/poses", _live(1, data, stale=(STALE,)))
        page.wait_for_selector(f'#coverage-layer image.coverage-cells[data-stale="{STALE}"]', timeout=WAIT_MS)
        lost = page.evaluate(DRAWN_JS)
        page.click("#coverage-toggle")
        page.wait_for_selector("#coverage-legend", state="hidden", timeout=WAIT_MS)
        off = page.locator("#coverage-layer image").count()
    finally:
        board.kill()
    assert not browser_page.errors, browser_page.errors
    assert (full["width"], full["height"]) == (grid["nx"], grid["ny"])
    cell = grid["cell_m"]
    assert full["place"] == [
        grid["x0"],
        -(grid["y0"] + grid["ny"] * cell),
        grid["nx"] * cell,
        grid["ny"] * cell,
    ]
    assert full["order"].index("coverage-layer") < full["order"].index("asset-layer")  # drawn beneath
    drawn = np.array(full["codes"]).reshape(grid["ny"], grid["nx"])
    np.testing.assert_array_equal(drawn, _expected(data))
    assert {0, 1, 2} <= set(np.unique(drawn).tolist())
    assert full["legend"] == _legend(data, drawn) and full["note"] is None
    without = np.array(lost["codes"]).reshape(grid["ny"], grid["nx"])
    np.testing.assert_array_equal(without, _expected(data, without=STALE))
    assert np.sum(without == 0) > np.sum(drawn == 0)  # the stale camera leaves deck blind
    assert lost["legend"] == _legend(data, without) and STALE in lost["note"]
    assert off == 0
