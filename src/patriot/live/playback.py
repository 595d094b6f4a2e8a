"""Playback: a rendered dataset's images or a video file, released on a clock as a camera would.

With ``realtime=True`` frame i is released at ``start + t_i`` and a frame whose successor is already
due is skipped (counted as dropped); with ``realtime=False`` the next frame is released as soon as
the consumer has taken the previous one. Decoding is OpenCV's (``cv2.imread``, ``cv2.VideoCapture``).
"""

from __future__ import annotations

import functools
import threading
import time
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from patriot.errors import PatriotError
from patriot.geometry.camera import Camera
from patriot.live.readers import CameraReader, Clock

# Longest real sleep while waiting for a due time on an injected clock (a test's, moved by hand).
# On the wall clock a reader sleeps until the frame is due: seven readers polling every 10 ms took
# the GIL 700 times a second from the pipeline (`patriot live` hrnet at 1920x1080: 0.80 steps/s
# polling, 1.28 steps/s at most 10 wake-ups a second, benchmarks/live.py).
_POLL_S = 0.01


class SharedStart:
    """The start time shared by the playback readers of one :func:`open_readers` call: set by the
    first reader to start, so every camera releases frame i at the same ``start + t_i``."""

    def __init__(self, clock: Clock):
        self._clock = clock
        self._lock = threading.Lock()
        self._t0: float | None = None

    def get(self) -> float:
        with self._lock:
            if self._t0 is None:
                self._t0 = self._clock()
            return self._t0


class FrameSequence(ABC):
    """A finite sequence of frames: indices (frame numbers), times (s, from the first frame),
    period (s, one pass including the last frame's interval), read(position) → image."""

    indices: list[int]
    times: list[float]
    period: float
    where: str

    @abstractmethod
    def read(self, position: int) -> np.ndarray | None:
        """The frame at ``position`` (0 … len(indices) - 1) as (H, W, 3) uint8 BGR, or None when
        it cannot be read."""

    def close(self) -> None:  # noqa: B027 - an optional hook: a sequence of files holds no decoder
        """Release the decoder."""


class ImageSequence(FrameSequence):
    """A camera's dataset images; times and period are on the dataset's clock (shared by all its
    cameras, from the dataset's first frame)."""

    def __init__(self, paths: list[Path], indices: list[int], times: list[float], period: float, where: str):
        self.paths = paths
        self.indices = indices
        self.times = times
        self.period = period
        self.where = where

    def read(self, position: int) -> np.ndarray | None:
        image = cv2.imread(str(self.paths[position]), cv2.IMREAD_COLOR)
        if image is None:
            raise PatriotError(f"{self.paths[position]}: cannot read the image")
        return image


class VideoSequence(FrameSequence):
    """A video file read in order; frame i at i / fps. Skipped frames are grabbed, not decoded."""

    def __init__(self, path: Path, fps: float, count: int):
        self.path = path
        self.fps = fps
        self.indices = list(range(count))
        self.times = [i / fps for i in range(count)]
        self.period = count / fps
        self.where = str(path)
        self._capture: Any = None
        self._position = 0  # the next frame the capture will return

    def read(self, position: int) -> np.ndarray | None:
        if self._capture is None or position < self._position:
            self.close()
            self._capture = cv2.VideoCapture(str(self.path), cv2.CAP_FFMPEG)
            self._position = 0
        while self._position < position:
            if not self._capture.grab():
                return None
            self._position += 1
        ok, image = self._capture.read()
        self._position += 1
        return image if ok else None

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None


class PlaybackReader(CameraReader):
    """Plays a finite source (dataset images or a video file) as if live.

    realtime=True: frame i is released at ``start + t_i`` (its ``capture_t``), a frame whose
    successor is already due is skipped (dropped); realtime=False: the next frame is released as
    soon as the consumer has taken the previous one (``capture_t`` = clock at release). ``loop``
    starts over after the last frame, one period later.
    """

    def __init__(
        self,
        camera: Camera,
        sequence: FrameSequence,
        start: SharedStart,
        *,
        realtime: bool,
        loop: bool,
        clock: Clock,
    ):
        super().__init__(camera, clock)
        self.sequence = sequence
        self._start = start
        self.realtime = realtime
        self.loop = loop

    @property
    def waits_for_consumer(self) -> bool:
        """Without ``realtime`` the next frame is released only once this one is taken."""
        return not self.realtime

    def _run(self) -> None:
        seq = self.sequence
        self._set_state(connected=True, error=None)
        t0 = self._start.get()
        n = len(seq.indices)
        lap = 0
        while not self._stop.is_set():
            for position in range(n):
                due = t0 + lap * seq.period + seq.times[position]
                if self.realtime:
                    if position + 1 < n:
                        next_due = t0 + lap * seq.period + seq.times[position + 1]
                    else:
                        next_due = t0 + (lap + 1) * seq.period if self.loop else float("inf")
                    verdict = self._wait_due(due, next_due)
                    if verdict == "stop":
                        return
                    if verdict == "skip":
                        self._count_dropped()
                        continue
                if self.realtime and isinstance(seq, ImageSequence):
                    load = functools.partial(self._checked_read, seq, position)
                    self._publish(None, due, seq.indices[position], load)
                    continue
                image = seq.read(position)
                if image is None:  # a video shorter than its header said
                    if position == 0:
                        self._set_state(connected=False, error=f"{seq.where}: no frame could be decoded")
                        return
                    break
                problem = self._check_size(image, f"{seq.where}: frame {seq.indices[position]}")
                if problem:
                    self._set_state(connected=False, error=problem)
                    return
                self._publish(image, due if self.realtime else self._clock(), seq.indices[position])
                if not self.realtime and self._wait_taken():
                    return
            if not self.loop:
                return
            lap += 1

    def _checked_read(self, seq: ImageSequence, position: int) -> np.ndarray:
        """A dataset image read when a consumer first asks for it; a missing, unreadable or
        wrongly sized one is a one-line error there."""
        image = seq.read(position)
        problem = self._check_size(image, f"{seq.where}: frame {seq.indices[position]}")
        if problem:
            raise PatriotError(problem)
        return image

    def _wait_due(self, due: float, next_due: float) -> str:
        """Wait until ``due`` on the clock: 'go', 'skip' (the next frame is already due), 'stop'."""
        while True:
            if self._stop.is_set():
                return "stop"
            now = self._clock()
            if now >= next_due:
                return "skip"
            if now >= due:
                return "go"
            if self._sleep(due - now if self._clock is time.time else min(due - now, _POLL_S)):
                return "stop"

    def _close(self) -> None:
        self.sequence.close()
