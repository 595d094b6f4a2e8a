"""End to end: `patriot track --board` (the oracle pipeline on a small render) into a real board;
an operator's move posted mid-run shows on the board at once, reaches the tracker, and every later
record keeps the corrected pose although the cameras still see the aircraft where it was."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from patriot.records import wrap_deg
from tests.board.conftest import AUTH, TOKEN

TRUTH = (250.0, 10.0, 90.0)  # a parked F/A-18, nose to port
CORRECTED = (256.0, 10.0, 120.0)
WAIT_S = 120.0  # the track process starts (imports, pipeline) in seconds; bounds every wait


@pytest.fixture(scope="module")
def render(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("track-corrections")
    scenario = root / "parked.json"
    asset = {"id": "AC101", "class": "fa18", "wings": "spread"}
    asset["keyframes"] = [{"t": 0, "x": TRUTH[0], "y": TRUTH[1], "yaw_deg": TRUTH[2]}]
    scenario.write_text(
        json.dumps({"name": "parked", "fps": 5, "duration_s": 8, "seed": 1, "assets": [asset]})
    )
    out = root / "render"
    argv = [sys.executable, "-m", "patriot", "render", str(scenario), "--out", str(out), "--scale", "0.25"]
    subprocess.run([*argv, "--cameras", "pano_2", "pano_3", "--quiet"], check=True, timeout=600)
    return out


def _state(url: str) -> dict:
    return httpx.get(f"{url}/api/state", timeout=5).json()


def test_a_move_made_mid_run_is_kept_by_the_later_records(render, board_process, tmp_path):
    url = board_process.url
    out = tmp_path / "poses.jsonl"
    command = [sys.executable, "-m", "patriot", "track", str(render), "--pipeline", "oracle", "--no-outline"]
    track = subprocess.Popen(
        [*command, "--out", str(out), "--board", url],
        env={**os.environ, "PATRIOT_BOARD_TOKEN": TOKEN},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + WAIT_S
        state = _state(url)
        while not (state["frame"] is not None and state["frame"] >= 2 and state["assets"]):
            assert time.monotonic() < deadline and track.poll() is None, "the track run never reached frame 2"
            time.sleep(0.02)
            state = _state(url)
        os.kill(track.pid, signal.SIGSTOP)  # the feed paused mid-run while the operator corrects
        try:
            stopped = _state(url)
            assert stopped["frame"] < 39, "the run ended before the correction could be made mid-run"
            body = {"id": "T001", "x": CORRECTED[0], "y": CORRECTED[1], "yaw_deg": CORRECTED[2]}
            move = httpx.post(f"{url}/api/corrections/move", json=body | {"operator": "e2e"}, headers=AUTH)
            assert move.status_code == 200, move.text
            shown = _state(url)["assets"][0]
            assert (shown["x"], shown["yaw_deg"], shown["corrected"]) == (256.0, 120.0, "moved")  # at once
        finally:
            os.kill(track.pid, signal.SIGCONT)
        _, err = track.communicate(timeout=WAIT_S)
    finally:
        if track.poll() is None:
            track.kill()
            track.communicate()
    assert track.returncode == 0, err
    assert f"track: board correction {move.json()['seq']} (move T001): applied" in err

    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(records) == 40
    frame = stopped["frame"]
    # the oracle's keypoints put the aircraft within centimetres of the truth before the move
    for line in records[: frame + 1]:
        (asset,) = line["assets"]
        assert math.hypot(asset["x"] - TRUTH[0], asset["y"] - TRUTH[1]) < 0.5
    # the record being made when the feed paused may predate the move; every one after keeps it,
    # one track only (none born where the cameras still see the aircraft)
    for line in records[frame + 2 :]:
        (asset,) = line["assets"]
        assert asset["id"] == "T001" and asset["predicted"] is False
        # the operator's pose is a measurement of σ 0.05 m and 0.2°, repeated each step
        assert (asset["x"], asset["y"]) == pytest.approx(CORRECTED[:2], abs=0.05)
        assert abs(wrap_deg(asset["yaw_deg"] - CORRECTED[2])) < 0.2
    # the board shows the feed's pose again (a record made with the move answered it): the corrected one
    final = _state(url)
    (asset,) = final["assets"]
    assert final["frame"] == 39 and asset["corrected"] is None
    assert (asset["x"], asset["y"]) == pytest.approx(CORRECTED[:2], abs=0.05)
