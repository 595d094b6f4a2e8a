"""`patriot live` on real MJPEG-over-HTTP streams into a real board: the frames arrive (the tracked
aircraft is where the renderer put it), records are written, the cameras' health messages show
the streams live, then stale within 2 s of the server going away, then reconnected.

Two cameras of a short quarter-scale render are served by the project's MJPEG server
(scripts/mjpeg_server.py: Python's http.server, multipart/x-mixed-replace of JPEG frames, looping)
and the hrnet pipeline with the shipped weights follows them.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from patriot.assets import aircraft_classes
from tests.board.conftest import TOKEN, BoardProcess
from tests.live.conftest import MjpegServer, terminate

pytestmark = pytest.mark.slow

CAMERAS = ("pano_2", "pano_3")  # pano_2 sees an aircraft, pano_3 the deck beside it
BOARD_OWES_S = 2.0  # a camera that stops delivering is shown stale on the board within this


@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("mjpeg-live") / "clip"
    argv = [sys.executable, "-m", "patriot", "render", "two-aircraft-occlusion", "--out", str(out)]
    argv += ["--scale", "0.25", "--max-frames", "10", "--cameras", *CAMERAS, "--quiet"]
    subprocess.run(argv, check=True)
    return out


def _wait(url: str, check, what: str, timeout_s: float) -> dict:
    deadline = time.monotonic() + timeout_s
    feed: dict | None = None
    while time.monotonic() < deadline:
        feed = httpx.get(f"{url}/api/state", timeout=5).json()["feed"]
        if feed and check(feed):
            return feed
        time.sleep(0.05)
    raise AssertionError(f"the board never showed {what} within {timeout_s} s: feed={feed}")


def _streaming(feed: dict) -> bool:
    """Both cameras live by a camera-health message (connected is the stream reader's)."""
    return feed["health_received_t"] is not None and all(
        c["connected"] is True and not c["stale"] for c in feed["cameras"]
    )


def test_live_follows_mjpeg_streams_flags_them_stale_and_reconnects(clip, tmp_path):
    server = MjpegServer({camera: clip / "frames" / camera for camera in CAMERAS}, tmp_path)
    sources = tmp_path / "streams.json"
    sources.write_text(json.dumps({"sources": server.start()}))
    board = BoardProcess(tmp_path / "board.sqlite3")
    out = tmp_path / "poses.jsonl"
    command = [sys.executable, "-m", "patriot", "live", str(sources), "--cameras", str(clip / "cameras.json")]
    command += ["--pipeline", "hrnet", "--no-outline", "--out", str(out), "--board", board.url]
    live = subprocess.Popen(
        command, env={**os.environ, "PATRIOT_BOARD_TOKEN": TOKEN}, stderr=subprocess.PIPE, text=True
    )
    try:
        captured: set[float] = set()  # capture times of the steps the board has shown

        def flowing(feed: dict) -> bool:
            if feed["capture_t"] is not None and _streaming(feed):
                captured.add(feed["capture_t"])
            return len(captured) >= 3

        first = _wait(board.url, flowing, "3 steps with both streams live", 180)
        assert [c["name"] for c in first["cameras"]] == list(CAMERAS)
        assert all(c["reconnects"] == 0 for c in first["cameras"])
        server.stop()
        stopped_t = time.time()
        _wait(board.url, lambda f: f["stale_cameras"] == list(CAMERAS), "both cameras stale", 30)
        flagged_after_s = time.time() - stopped_t
        server.start()  # the same port: the same URLs
        restarted_t = time.time()
        back = _wait(
            board.url,
            lambda f: (
                _streaming(f)
                and all(c["reconnects"] >= 1 for c in f["cameras"])
                and (f["capture_t"] or 0.0) > restarted_t
            ),
            "both streams reconnected and a step of their new frames",
            60,
        )
        assert back["stale_cameras"] == []
    finally:
        try:
            stderr = terminate(live)
        finally:
            board.kill()
            server.stop()
    assert live.returncode == 0, stderr[-3000:]
    assert flagged_after_s <= BOARD_OWES_S
    records = [json.loads(line) for line in out.read_text().splitlines()]
    steps = [r for r in records if r["capture_t"] is not None]
    assert len(steps) >= 4
    assert all([c["name"] for c in r["cameras"]] == list(CAMERAS) for r in records)
    summary = json.loads(out.with_suffix(".summary.json").read_text())
    assert summary["reason"] == "stopped" and summary["board_failures"] == 0
    assert summary["board_health_messages"] > 0
    for camera in CAMERAS:
        # three steps of its frames before the server stopped, one of new frames after it came
        # back: the reader's count runs on across the reconnect (how many more arrive in between
        # depends on the machine's speed, so no more is asserted)
        assert summary["cameras"][camera]["frames"] >= len(captured) + 1
        assert summary["cameras"][camera]["reconnects"] >= 1
    # the served pictures were seen: an aircraft tracked where the renderer put one. Over the
    # clip's 2 s its aircraft move under 3 m and lie 40 m apart, so 5 m picks out one of them
    truth = [
        (a["x"], a["y"])
        for line in (clip / "truth.jsonl").read_text().splitlines()
        for a in json.loads(line)["assets"]
        if a["class"] in aircraft_classes()
    ]
    tracked = [(a["x"], a["y"]) for r in steps for a in r["assets"] if a["class"] in aircraft_classes()]
    assert tracked
    assert min(math.dist(p, q) for p in tracked for q in truth) <= 5.0
