"""A camera reader: one thread per camera that keeps only its newest frame, and the frame it keeps.

A reader never queues: a frame replaced before the consumer takes it (``latest()`` or
``wait_newer()``) is counted in ``dropped``. The kinds of reader are in
:mod:`patriot.live.playback` (a recording played as live) and :mod:`patriot.live.streams`
(RTSP, HTTP MJPEG, V4L2); :func:`patriot.live.sources.open_readers` opens them.
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from patriot.errors import PatriotError
from patriot.geometry.camera import Camera

Clock = Callable[[], float]


@dataclass(frozen=True)
class CameraFrame:
    """One frame: camera name, image (H, W, 3) uint8 BGR, capture_t (wall-clock seconds since the
    epoch when the frame was captured — for playback the time it was released as 'live'; for
    streams the time the reader got it), index (for playback sources the dataset/video frame
    number; for streams a counter from 0).

    A played dataset's frame is decoded when its image is first asked for (``load``), so the
    frames a slow pipeline never takes cost no decoding: 7 cameras' 1920×1080 PNGs at 5 fps would
    otherwise take most of a core."""

    camera: str
    pixels: np.ndarray | None
    capture_t: float
    index: int
    load: Callable[[], np.ndarray] | None = field(default=None, repr=False, compare=False)

    @property
    def image(self) -> np.ndarray:
        if self.pixels is None:
            if self.load is None:
                raise ValueError(f"camera {self.camera!r} frame {self.index}: no image")
            object.__setattr__(self, "pixels", self.load())  # decoded once, on first use
        return self.pixels


@dataclass(frozen=True)
class ReaderStatus:
    """A reader's health: connected (a stream is open, or playback is running), last_capture_t
    (seconds since the epoch, of the newest frame; None before the first), frames (released so
    far), dropped (released but replaced before the consumer took them, or skipped to keep up with
    real time), reconnects (successful reopenings of a lost stream), error (the last problem, one
    line; None while all is well), ended (a finite source played to its end without ``loop``)."""

    camera: str
    connected: bool
    last_capture_t: float | None
    frames: int
    dropped: int
    reconnects: int
    error: str | None
    ended: bool = False


class CameraReader(ABC):
    """One camera's reader thread; it keeps ONLY the newest frame (no growing queue).

    Subclasses implement ``_run`` (the thread body) with ``_publish`` and ``_sleep``.
    """

    def __init__(self, camera: Camera, clock: Clock = time.time):
        self.camera = camera.name
        self.width = camera.width
        self.height = camera.height
        self._clock = clock
        self._cond = threading.Condition()
        self._latest: CameraFrame | None = None
        self._taken = True  # the consumer has the newest frame (or there is none)
        self._frames = 0
        self._dropped = 0
        self._reconnects = 0
        self._connected = False
        self._error: str | None = None
        self._ended = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- consumer side ---------------------------------------------------------------------------

    @property
    def waits_for_consumer(self) -> bool:
        """Whether the reader holds its newest frame until it is taken (then its frame's age says
        how long the consumer took, not that the camera stopped): False for a live camera."""
        return False

    def start(self) -> None:
        """Start the reader thread (once)."""
        if self._thread is not None:
            raise RuntimeError(f"reader for camera {self.camera!r} already started")
        self._thread = threading.Thread(target=self._run_guarded, name=f"reader-{self.camera}", daemon=True)
        self._thread.start()

    @property
    def started(self) -> bool:
        return self._thread is not None

    def latest(self) -> CameraFrame | None:
        """The newest frame (None before the first); never blocks."""
        with self._cond:
            if self._latest is not None and not self._taken:
                self._taken = True
                self._cond.notify_all()
            return self._latest

    def peek(self) -> CameraFrame | None:
        """The newest frame without taking it (a reader that waits for the consumer, a playback
        without ``realtime``, releases its next frame only once this one is taken by ``latest``)."""
        with self._cond:
            return self._latest

    def wait_newer(self, index_after: int | None, timeout_s: float) -> CameraFrame | None:
        """The newest frame once its index differs from ``index_after`` (any frame if None).

        Waits at most ``timeout_s`` seconds (real time); None on timeout or when the source has
        ended (or the reader stopped) with no such frame.
        """
        deadline = time.monotonic() + max(0.0, timeout_s)
        with self._cond:
            while True:
                frame = self._latest
                if frame is not None and (index_after is None or frame.index != index_after):
                    if not self._taken:
                        self._taken = True
                        self._cond.notify_all()
                    return frame
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self._ended or self._stop.is_set():
                    return None
                self._cond.wait(remaining)

    def status(self) -> ReaderStatus:
        """A snapshot of the reader's counters and health."""
        with self._cond:
            return ReaderStatus(
                camera=self.camera,
                connected=self._connected,
                last_capture_t=None if self._latest is None else self._latest.capture_t,
                frames=self._frames,
                dropped=self._dropped,
                reconnects=self._reconnects,
                error=self._error,
                ended=self._ended,
            )

    def stop(self) -> None:
        """Stop the thread, join it and release the capture."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        self._close()

    # -- reader side -----------------------------------------------------------------------------

    @abstractmethod
    def _run(self) -> None:
        """The reader thread's loop: deliver frames until :meth:`stop` is called."""

    def _close(self) -> None:  # noqa: B027 - an optional hook: not every reader holds a capture
        """Release what the reader holds (called after the thread has ended)."""

    def _run_guarded(self) -> None:
        try:
            self._run()
        except PatriotError as exc:  # e.g. a dataset image that cannot be read
            self._set_state(connected=False, error=str(exc))
        except Exception as exc:  # a reader thread must never die silently
            self._set_state(connected=False, error=f"{type(exc).__name__}: {exc}")
        finally:
            with self._cond:
                self._ended = not self._stop.is_set()
                self._connected = False
                self._cond.notify_all()

    def _publish(
        self,
        image: np.ndarray | None,
        capture_t: float,
        index: int,
        load: Callable[[], np.ndarray] | None = None,
    ) -> None:
        frame = CameraFrame(self.camera, image, capture_t, index, load)
        with self._cond:
            if not self._taken:
                self._dropped += 1
            self._latest = frame
            self._taken = False
            self._frames += 1
            self._cond.notify_all()

    def _count_dropped(self, n: int = 1) -> None:
        with self._cond:
            self._dropped += n

    def _set_state(self, *, connected: bool, error: str | None, reconnected: bool = False) -> None:
        with self._cond:
            self._connected = connected
            self._error = error
            if reconnected:
                self._reconnects += 1

    def _sleep(self, seconds: float) -> bool:
        """Sleep (real time) unless stopped; True when stopped."""
        return self._stop.wait(max(0.0, seconds))

    def _wait_taken(self) -> bool:
        """Block until the consumer has taken the newest frame; True when stopped."""
        with self._cond:
            while not self._taken and not self._stop.is_set():
                self._cond.wait(0.5)
        return self._stop.is_set()

    def _check_size(self, image: np.ndarray, where: str) -> str | None:
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            return f"{where}: expected a 3-channel 8-bit image, got shape {image.shape} {image.dtype}"
        height, width = image.shape[:2]
        if (width, height) != (self.width, self.height):
            return (
                f"{where}: frames are {width}×{height} but camera {self.camera!r} is "
                f"{self.width}×{self.height}"
            )
        return None
