"""Time steps assembled from live cameras: each camera's newest frame, within a sync tolerance.

Cameras deliver on their own clocks. :class:`StepAssembler` looks at the newest frame of each
camera's reader (:mod:`patriot.live.sources` keeps only the newest) and makes a time step once every
camera that is not stale has a frame newer than the one it gave the previous step, or once the
first of those new frames has waited ``tolerance_s`` (a lagging camera does not hold the others
back). The step holds the frames whose capture times lie within ``tolerance_s`` of its newest
frame; older ones are left out of this step (counted as ``late``). Frames a reader replaced before
a step took them are dropped there, never queued, so the step is always the newest there is.

A camera is **stale** when its newest frame is older than ``stale_after_s`` (or it has delivered
none): it is left out of steps, and the step's camera health says so. A reader that holds its frame
until it is taken (a recording played without ``--realtime``: ``waits_for_consumer``) is never
stale for its frame's age, which there only says how long the last step took. The first step waits up to
``stale_after_s`` for every camera's first frame, so a run does not start with cameras missing.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Protocol

import numpy as np


class LiveFrame(Protocol):
    """A decoded camera frame (:class:`patriot.live.readers.CameraFrame`)."""

    camera: str
    image: np.ndarray  # (H, W, 3) uint8 BGR
    capture_t: float  # wall-clock seconds since the epoch
    index: int  # the source's frame number (playback) or a counter from 0 (streams)


class FrameReader(Protocol):
    """One camera's reader (:class:`patriot.live.readers.CameraReader`): ``peek`` the newest frame
    without taking it, ``latest`` the newest frame, taken; neither blocks."""

    def peek(self) -> LiveFrame | None: ...

    def latest(self) -> LiveFrame | None: ...


@dataclass(frozen=True)
class CameraHealth:
    """One camera at one time step: ``stale`` when its newest frame is older than the assembler's
    ``stale_after_s`` (or there is none); ``age_s`` [s] the age of its newest frame then (None:
    no frame yet); ``in_step`` whether its frame is in the step."""

    name: str
    stale: bool
    age_s: float | None
    in_step: bool

    def to_json(self) -> dict[str, object]:
        age = None if self.age_s is None else round(self.age_s, 3)
        return {"name": self.name, "stale": self.stale, "age_s": age, "in_step": self.in_step}


@dataclass(frozen=True)
class LiveStep:
    """One assembled time step.

    frames: camera → its frame in this step; capture_t [s since the epoch]: the earliest capture
    time among them (latencies are counted from it); skew_s [s]: newest minus earliest capture time;
    frame: the frame number most of the step's cameras carry; cameras: every camera's health,
    taken at cameras_t [s since the epoch] (when the step was assembled).
    """

    frames: dict[str, LiveFrame]
    capture_t: float
    skew_s: float
    frame: int
    cameras: tuple[CameraHealth, ...]
    cameras_t: float

    @property
    def images(self) -> dict[str, np.ndarray]:
        """camera → (H, W, 3) uint8 BGR. Frames decoded on first use (a played dataset's) are
        decoded on two threads: OpenCV's decoders release the GIL."""
        names = list(self.frames)
        with ThreadPoolExecutor(max_workers=2) as pool:
            decoded = list(pool.map(lambda name: self.frames[name].image, names))
        return dict(zip(names, decoded, strict=True))


class StepAssembler:
    """Makes :class:`LiveStep` s from the readers' newest frames (module doc).

    tolerance_s [s]: how far apart the capture times of one step's frames may be, and how long a
    step waits for a lagging camera (default 0.25 s: a little over the frame period of a 5 fps
    feed, since unsynchronised cameras' newest frames lie up to one period apart).
    stale_after_s [s]: a camera whose newest frame is older is stale (default 1 s).
    """

    def __init__(
        self,
        readers: dict[str, FrameReader],
        *,
        tolerance_s: float = 0.25,
        stale_after_s: float = 1.0,
        clock: Callable[[], float],
    ) -> None:
        if tolerance_s < 0 or stale_after_s <= 0:
            raise ValueError("tolerance_s must be >= 0 and stale_after_s > 0")
        self.readers = readers
        self.tolerance_s = tolerance_s
        self.stale_after_s = stale_after_s
        self.clock = clock
        self._used: dict[str, tuple[int, float]] = {}  # camera → (index, capture_t) of its last step
        self._first_look: float | None = None
        self.late = 0  # frames left out of a step for being older than the tolerance

    def _is_new(self, name: str, frame: LiveFrame) -> bool:
        used = self._used.get(name)
        return used is None or (frame.index, frame.capture_t) != used

    def _is_stale(self, name: str, frame: LiveFrame | None, now: float) -> bool:
        if frame is None:
            return True
        waits = getattr(self.readers[name], "waits_for_consumer", False)
        return not waits and now - frame.capture_t > self.stale_after_s

    def health(
        self, newest: dict[str, LiveFrame | None], in_step: set[str], now: float
    ) -> tuple[CameraHealth, ...]:
        out = []
        for name in self.readers:
            frame = newest.get(name)
            age = None if frame is None else max(0.0, now - frame.capture_t)
            out.append(CameraHealth(name, self._is_stale(name, frame, now), age, name in in_step))
        return tuple(out)

    def cameras_now(self, now: float | None = None) -> tuple[CameraHealth, ...]:
        """Every camera's health at ``now`` [s since the epoch; default the clock's], without
        making a step (safe from another thread: it only peeks at the readers)."""
        newest = {name: reader.peek() for name, reader in self.readers.items()}
        return self.health(newest, set(), self.clock() if now is None else now)

    def next_step(self) -> LiveStep | None:
        """The newest complete step if one is ready now, else None (call again soon)."""
        now = self.clock()
        newest = {name: reader.peek() for name, reader in self.readers.items()}
        fresh = {
            name: frame
            for name, frame in newest.items()
            if frame is not None and not self._is_stale(name, frame, now)
        }
        new = {name: frame for name, frame in fresh.items() if self._is_new(name, frame)}
        if not new:
            return None
        if self._first_look is None:
            self._first_look = now
        starting = (
            any(frame is None for frame in newest.values()) and now - self._first_look < self.stale_after_s
        )
        if starting:
            return None  # at the start, every camera's first frame is waited for (up to stale_after_s)
        waiting_since = min(frame.capture_t for frame in new.values())
        if len(new) < len(fresh) and now - waiting_since < self.tolerance_s:
            return None  # a live camera's next frame is due: wait for it, at most the tolerance
        reference = max(frame.capture_t for frame in new.values())
        frames = {n: f for n, f in new.items() if reference - f.capture_t <= self.tolerance_s}
        self.late += len(new) - len(frames)
        for name, frame in frames.items():
            self._used[name] = (frame.index, frame.capture_t)
            self.readers[name].latest()  # taken: a reader that waits for its consumer goes on
        indices = [frame.index for frame in frames.values()]
        frame_number = max(set(indices), key=lambda i: (indices.count(i), i))
        earliest = min(frame.capture_t for frame in frames.values())
        return LiveStep(
            frames=dict(sorted(frames.items())),
            capture_t=earliest,
            skew_s=reference - earliest,
            frame=frame_number,
            cameras=self.health(newest, set(frames), now),
            cameras_t=now,
        )
