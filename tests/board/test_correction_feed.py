"""The feeds' side of corrections: `patriot live`'s board feed posts records with the corrections
its tracker took and brings new ones back (from its sender thread), for the loop's thread to apply
between steps."""

from __future__ import annotations

import time

import httpx

from patriot.live.board_feed import BoardFeed
from patriot.tracking.corrections import Correction
from tests.board.conftest import AUTH, pose, record


class RecordingTracker:
    """Takes every correction, remembering it and the time it came at."""

    def __init__(self) -> None:
        self.taken: list[tuple[Correction, float]] = []

    def apply_correction(self, correction: Correction, t: float) -> bool:
        self.taken.append((correction, t))
        return True


def _sent(feed: BoardFeed, timeout_s: float = 30.0) -> None:
    """Wait (bounded) until the feed's sender has posted everything queued."""
    deadline = time.monotonic() + timeout_s
    while not feed.idle():
        assert time.monotonic() < deadline, "the feed did not send its records"
        time.sleep(0.01)


def test_the_live_feed_brings_corrections_back_once_and_answers_them(board_process, capsys):
    url = board_process.url
    tracker = RecordingTracker()
    feed = BoardFeed(url, "test-token-9f2c", source="test")
    run = feed.client.run
    feed.post(record(0, 0.0, pose("T001", 250.0, 10.0, 90.0)))
    _sent(feed)
    reply = httpx.post(
        f"{url}/api/corrections/move", json={"id": "T001", "x": 256.0, "y": 10.0}, headers=AUTH
    )
    move = reply.json()
    assert httpx.get(f"{url}/api/state").json()["assets"][0]["corrected"] == "moved"
    # the record made before the tracker took the move: posted with corrections_seq 0, its reply
    # names the move, which is fetched and applied at the record's time
    feed.post(record(1, 0.2, pose("T001", 250.0, 10.0, 90.0)))
    _sent(feed)
    feed.apply_corrections(tracker, 0.2)  # the loop's thread, between two steps
    assert [(c.seq, c.action, c.asset_id, c.x, t) for c, t in tracker.taken] == [
        (move["seq"], "move", "T001", 256.0, 0.2)
    ]
    assert httpx.get(f"{url}/api/state").json()["assets"][0]["x"] == 256.0  # not answered by it
    feed.post(record(2, 0.4, pose("T001", 256.0, 10.0, 90.0)))  # made with the move: answers it
    _sent(feed)
    assert feed.apply_corrections(tracker, 0.4) == []
    feed.close()
    state = httpx.get(f"{url}/api/state").json()
    assert (state["run"], state["assets"][0]["corrected"]) == (run, None)
    assert len(tracker.taken) == 1 and feed.failures == 0  # nothing fetched twice
    assert f"live: board correction {move['seq']} (move T001): applied" in capsys.readouterr().err
