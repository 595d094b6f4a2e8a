"""Replaying a poses file (SPEC 3) into a board at its own pace: ``patriot board --replay`` and the demo.

Records are validated up front (a bad one is a :class:`PatriotError` naming its line), then fed at
``speed`` times real time, scheduled on a monotonic clock so the pace does not drift. Each replay
is one feed run of its own on the board. With ``loop=True`` the file repeats, its times and frames
shifted by one file length per pass so the run's board time keeps moving forward (its history stays
in order).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from fastapi import FastAPI
from pydantic import ValidationError

from patriot.board.client import BoardClient
from patriot.board.schemas import PosesIn
from patriot.board.service import BoardService
from patriot.board.store import EventStore
from patriot.errors import PatriotError
from patriot.io import read_jsonl

Target = BoardService | FastAPI | EventStore | BoardClient


def validate_records(records: Iterable[dict[str, Any]], where: str = "poses") -> list[PosesIn]:
    """Validate poses records; the first bad one is an error naming its line and field."""
    valid = []
    for number, record in enumerate(records, start=1):
        try:
            valid.append(PosesIn.model_validate(record))
        except ValidationError as exc:
            first = exc.errors()[0]
            field = ".".join(str(part) for part in first["loc"]) or "record"
            raise PatriotError(f"{where}: line {number}: {field}: {first['msg']}") from None
    if not valid:
        raise PatriotError(f"{where}: no poses records")
    return valid


def load_poses_file(path: str | Path) -> list[PosesIn]:
    """Read and validate a poses ``.jsonl`` file."""
    return validate_records(read_jsonl(path), str(path))


def _sink(target: Target, source: str) -> Callable[[PosesIn], object]:
    """A function feeding one record into ``target``, in a run started for this replay."""
    if isinstance(target, FastAPI):
        target = target.state.board
    if isinstance(target, EventStore):
        target = BoardService(target)
    if isinstance(target, BoardService):
        run = target.start_run(source=source)
        return lambda record: target.ingest_poses(record, run)
    if isinstance(target, BoardClient):
        target.start_run(source)
        return lambda record: target.post_poses(record.model_dump(by_alias=True))
    raise TypeError(f"cannot replay into {type(target).__name__}")


def replay_poses(
    target: Target,
    records: Iterable[dict[str, Any] | PosesIn],
    speed: float | None = 1.0,
    loop: bool = False,
    stop: threading.Event | None = None,
    source: str = "replay",
) -> int:
    """Feed poses records into a board, as one new run; returns how many were fed.

    target: a :class:`BoardService`, an app from :func:`create_app`, an :class:`EventStore` (logged
    without a live page) or a :class:`BoardClient` (over HTTP). speed: times real time; None or inf
    feeds as fast as possible. stop: set it to end a looping replay. source: the run's source.
    """
    records = list(records)
    if all(isinstance(r, PosesIn) for r in records) and records:
        items: list[PosesIn] = records  # type: ignore[assignment]
    else:
        items = validate_records(
            r.model_dump(by_alias=True) if isinstance(r, PosesIn) else r for r in records
        )
    if speed is not None and not (speed > 0):
        raise PatriotError(f"replay: speed must be > 0, got {speed}")
    paced = speed is not None and math.isfinite(speed)
    feed = _sink(target, source)
    t_first, t_last = items[0].t, items[-1].t
    step = (t_last - t_first) / (len(items) - 1) if len(items) > 1 else 1.0
    t_period = t_last - t_first + step
    frame_period = items[-1].frame - items[0].frame + 1
    start = time.monotonic()
    fed = 0
    lap = 0
    while True:
        for record in items:
            if stop is not None and stop.is_set():
                return fed
            t = record.t + lap * t_period
            if paced:
                delay = start + (t - t_first) / speed - time.monotonic()
                if delay > 0 and (stop.wait(delay) if stop is not None else time.sleep(delay)):
                    return fed
            if lap:
                record = record.model_copy(update={"t": t, "frame": record.frame + lap * frame_period})
            feed(record)
            fed += 1
        lap += 1
        if not loop:
            return fed
