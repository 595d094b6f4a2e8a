"""Camera readers for live input: one thread per camera, each keeping only its newest frame.

:func:`open_readers` opens SOURCE for the cameras of a camera file and returns one
:class:`CameraReader` per camera. SOURCE is one of

* a rendered dataset folder (``DIR/frames/<camera>/<frame:06d>.png``): played back at the frame
  times of ``DIR/truth.jsonl`` (``frame / 10`` s, the scenario default rate, for a frame it does
  not list), every camera on one shared clock;
* a folder of per-camera videos named after their cameras (``pano_1.mp4``, ``fixed_fwd.avi``, ...):
  each played back at its own frame rate, all started together;
* a sources file, JSON ``{"sources": {"pano_1": "rtsp://127.0.0.1:8554/pano_1", ...}}``, naming one
  source per camera: ``rtsp://`` or ``rtsps://`` (RTSP), ``http://`` or ``https://`` (MJPEG over
  HTTP), ``/dev/videoN`` or ``v4l2://N`` (a V4L2 device), or the path of a video file (relative
  to the sources file), played back as above.

Decoding is OpenCV's (``cv2.VideoCapture``: its FFmpeg back end for files, RTSP and HTTP, V4L2
for devices; ``cv2.imread`` for dataset images). Everything is checked before any thread starts:
a missing source, a camera without frames or without a source, an unknown camera, an unsupported
URL, a stream that does not open within the open timeout, and a resolution that differs from the
camera file are each a one-line :class:`PatriotError`.

A reader never queues: a frame that is replaced before the consumer takes it (``latest()`` or
``wait_newer()``) is counted in ``dropped``. Playback with ``realtime=True`` releases frame i at
``start + t_i`` on the given clock and skips (and counts as dropped) a frame whose successor is
already due; ``realtime=False`` releases the next frame as soon as the consumer has taken the
previous one. A stream reader that loses its stream (it ends, errors or stalls past the read
timeout) shows ``connected=False`` and the error, then reopens it after 0.5 s, doubling the wait
up to 5 s while it keeps failing; each successful reopening counts in ``reconnects``. Other
cameras are unaffected.
"""

from __future__ import annotations

import functools
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from patriot.errors import PatriotError
from patriot.geometry.camera import Camera
from patriot.io import read_json, read_jsonl

Clock = Callable[[], float]

DEFAULT_FPS = 10.0  # a rendered scenario's default frame rate, for frames truth.jsonl does not time
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".m4v", ".webm", ".mpg", ".mpeg", ".ts")
BACKOFF_FIRST_S = 0.5
BACKOFF_MAX_S = 5.0
_POLL_S = 0.01  # longest real sleep while waiting for a due time (the clock may be injected)
_V4L2_URL = re.compile(r"^(?:v4l2://(?P<number>\d+)|v4l2://(?P<path>/dev/video\d+)|(?P<dev>/dev/video\d+))$")
_URL_SCHEME = re.compile(r"^(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://")
_STREAM_SCHEMES = ("rtsp", "rtsps", "http", "https")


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


class CameraReader:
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

    def _run(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _close(self) -> None:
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


# --------------------------------------------------------------------------------------------
# playback: a rendered dataset's images or a video file, released on a clock


class _SharedStart:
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


class _FrameSequence:
    """A finite sequence of frames: indices (frame numbers), times (s, from the first frame),
    period (s, one pass including the last frame's interval), read(position) → image."""

    indices: list[int]
    times: list[float]
    period: float
    where: str

    def read(self, position: int) -> np.ndarray | None:
        raise NotImplementedError

    def close(self) -> None:
        """Release the decoder."""


class _ImageSequence(_FrameSequence):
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


class _VideoSequence(_FrameSequence):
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
        sequence: _FrameSequence,
        start: _SharedStart,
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
                if self.realtime and isinstance(seq, _ImageSequence):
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

    def _checked_read(self, seq: _ImageSequence, position: int) -> np.ndarray:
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
            if self._sleep(min(due - now, _POLL_S)):
                return "stop"

    def _close(self) -> None:
        self.sequence.close()


# --------------------------------------------------------------------------------------------
# streams: RTSP, HTTP (MJPEG) and V4L2, reopened with back-off


@dataclass(frozen=True)
class StreamSpec:
    """Where a stream comes from: url as written, backend 'ffmpeg' (RTSP, HTTP) or 'v4l2',
    device (the V4L2 device path or number)."""

    url: str
    backend: str
    device: str | int | None = None


def open_stream(
    spec: StreamSpec, width: int, height: int, open_timeout_s: float, read_timeout_s: float
) -> Any:
    """Open a stream with OpenCV; a cv2.VideoCapture, or None if it did not open in time."""
    if spec.backend == "v4l2":
        capture = cv2.VideoCapture(spec.device, cv2.CAP_V4L2)
        if capture.isOpened():
            capture.set(cv2.CAP_PROP_FRAME_WIDTH, width)
            capture.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
    else:
        params = [
            cv2.CAP_PROP_OPEN_TIMEOUT_MSEC,
            int(open_timeout_s * 1000),
            cv2.CAP_PROP_READ_TIMEOUT_MSEC,
            int(read_timeout_s * 1000),
        ]
        capture = cv2.VideoCapture(spec.url, cv2.CAP_FFMPEG, params)
    if not capture.isOpened():
        capture.release()
        return None
    return capture


class StreamReader(CameraReader):
    """Reads a live stream; reopens it with back-off (0.5 s doubling to 5 s) when it is lost.

    Frame indices count from 0 and go on counting across reopenings.
    """

    def __init__(
        self,
        camera: Camera,
        spec: StreamSpec,
        capture: Any,
        *,
        clock: Clock,
        open_timeout_s: float,
        read_timeout_s: float,
    ):
        super().__init__(camera, clock)
        self.spec = spec
        self._capture = capture  # opened (and checked) by open_readers
        self._open_timeout_s = open_timeout_s
        self._read_timeout_s = read_timeout_s

    def _run(self) -> None:
        counter = 0
        backoff = BACKOFF_FIRST_S
        if self._capture is not None:
            self._set_state(connected=True, error=None)
        while not self._stop.is_set():
            if self._capture is None:
                capture = open_stream(
                    self.spec, self.width, self.height, self._open_timeout_s, self._read_timeout_s
                )
                if capture is None:
                    self._set_state(connected=False, error=f"{self.spec.url}: cannot open the stream")
                    if self._sleep(backoff):
                        return
                    backoff = min(2 * backoff, BACKOFF_MAX_S)
                    continue
                self._capture = capture
                self._set_state(connected=True, error=None, reconnected=True)
            ok, image = self._capture.read()
            if self._stop.is_set():
                return
            problem = None
            if not ok or image is None:
                problem = f"{self.spec.url}: the stream ended or stalled"
            else:
                problem = self._check_size(image, self.spec.url)
            if problem:
                self._set_state(connected=False, error=problem)
                self._release()
                if self._sleep(backoff):
                    return
                backoff = min(2 * backoff, BACKOFF_MAX_S)
                continue
            backoff = BACKOFF_FIRST_S
            self._publish(image, self._clock(), counter)
            counter += 1

    def _release(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None

    def _close(self) -> None:
        self._release()


# --------------------------------------------------------------------------------------------
# opening a SOURCE


def open_readers(
    source: Path | str,
    cameras: list[Camera],
    *,
    realtime: bool = True,
    loop: bool = False,
    clock: Callable[[], float] = time.time,
    open_timeout_s: float = 5.0,
    read_timeout_s: float = 2.0,
) -> dict[str, CameraReader]:
    """One reader per camera (in camera-file order), not yet started; see the module docstring.

    source: a rendered dataset folder, a folder of per-camera videos, or a sources JSON file.
    realtime, loop: playback pacing (ignored by live streams). clock: seconds since the epoch,
    for ``capture_t`` and the playback schedule. open_timeout_s, read_timeout_s: how long a
    stream may take to open, and to deliver the next frame before it counts as lost.
    Raises a one-line :class:`PatriotError` for any problem, before a thread starts.
    """
    path = Path(source)
    if not cameras:
        raise PatriotError("no cameras to read")
    if not path.exists():
        raise PatriotError(f"{path}: no such file or folder")
    start = _SharedStart(clock)
    playback = dict(realtime=realtime, loop=loop, clock=clock)
    if path.is_dir():
        if (path / "frames").is_dir() or (path / "cameras.json").is_file():
            sequences = _dataset_sequences(path, cameras)
        else:
            sequences = {c.name: _video_sequence(_camera_video(path, c), c) for c in cameras}
        return {c.name: PlaybackReader(c, sequences[c.name], start, **playback) for c in cameras}
    if path.suffix.lower() != ".json":
        raise PatriotError(
            f"{path}: expected a rendered dataset folder, a folder of per-camera videos or a "
            "sources .json file"
        )
    specs = _read_sources_file(path, cameras)
    by_name = {c.name: c for c in cameras}
    readers: dict[str, CameraReader] = {}
    videos = {
        name: _video_sequence(spec, by_name[name]) for name, spec in specs.items() if isinstance(spec, Path)
    }
    streams = {name: spec for name, spec in specs.items() if isinstance(spec, StreamSpec)}
    captures = _open_streams(streams, by_name, open_timeout_s, read_timeout_s)  # the files are fine
    for camera in cameras:
        spec = specs[camera.name]
        if isinstance(spec, StreamSpec):
            readers[camera.name] = StreamReader(
                camera,
                spec,
                captures[camera.name],
                clock=clock,
                open_timeout_s=open_timeout_s,
                read_timeout_s=read_timeout_s,
            )
        else:
            readers[camera.name] = PlaybackReader(camera, videos[camera.name], start, **playback)
    return readers


def _dataset_sequences(root: Path, cameras: list[Camera]) -> dict[str, _FrameSequence]:
    times: dict[int, float] = {}
    truth_path = root / "truth.jsonl"
    if truth_path.is_file():
        for line_no, record in enumerate(read_jsonl(truth_path), start=1):
            try:
                times[int(record["frame"])] = float(record["t"])
            except (KeyError, TypeError, ValueError):
                raise PatriotError(f"{truth_path}: line {line_no}: needs numbers 'frame' and 't'") from None
    found: dict[str, list[Path]] = {}
    for camera in cameras:
        folder = root / "frames" / camera.name
        if not folder.is_dir():
            raise PatriotError(f"{folder}: missing (camera {camera.name!r} has no frames in the dataset)")
        paths = sorted((p for p in folder.glob("*.png") if p.stem.isdigit()), key=lambda p: int(p.stem))
        if not paths:
            raise PatriotError(f"{folder}: no frames (expected <frame:06d>.png)")
        first = cv2.imread(str(paths[0]), cv2.IMREAD_COLOR)
        if first is None:
            raise PatriotError(f"{paths[0]}: cannot read the image")
        height, width = first.shape[:2]
        if (width, height) != (camera.width, camera.height):
            raise PatriotError(
                f"{paths[0]}: frames are {width}×{height} but camera {camera.name!r} is "
                f"{camera.width}×{camera.height}"
            )
        found[camera.name] = paths
    # One clock for all cameras: times from the dataset's first frame; one pass lasts until one
    # frame interval after the last frame of any camera.
    all_indices = sorted({int(p.stem) for paths in found.values() for p in paths})
    all_times = [times.get(i, i / DEFAULT_FPS) for i in all_indices]
    t_first = min(all_times)
    steps = np.diff(sorted(all_times))
    steps = steps[steps > 0]
    step = float(np.median(steps)) if len(steps) else 1.0 / DEFAULT_FPS
    period = max(all_times) - t_first + step
    sequences: dict[str, _FrameSequence] = {}
    for camera in cameras:
        paths = found[camera.name]
        indices = [int(p.stem) for p in paths]
        frame_times = [times.get(i, i / DEFAULT_FPS) - t_first for i in indices]
        folder = str(root / "frames" / camera.name)
        sequences[camera.name] = _ImageSequence(paths, indices, frame_times, period, folder)
    return sequences


def _camera_video(folder: Path, camera: Camera) -> Path:
    found = [p for p in folder.iterdir() if p.stem == camera.name and p.suffix.lower() in VIDEO_SUFFIXES]
    if not found:
        raise PatriotError(
            f"{folder}: no video for camera {camera.name!r} (expected {camera.name}.mp4, .avi, .mkv, ...)"
        )
    if len(found) > 1:
        names = ", ".join(sorted(p.name for p in found))
        raise PatriotError(f"{folder}: more than one video for camera {camera.name!r} ({names})")
    return found[0]


def _video_sequence(path: Path, camera: Camera) -> _VideoSequence:
    if not path.is_file():
        raise PatriotError(f"{path}: no such video file")
    capture = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    try:
        if not capture.isOpened():
            raise PatriotError(f"{path}: cannot open as a video (unknown format or damaged file)")
        size = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        if size != (camera.width, camera.height):
            raise PatriotError(
                f"{path}: frames are {size[0]}×{size[1]} but camera {camera.name!r} is "
                f"{camera.width}×{camera.height}"
            )
        fps = float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
        count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    finally:
        capture.release()
    if not fps > 0:
        raise PatriotError(f"{path}: the video's frame rate is unknown")
    if count <= 0:
        raise PatriotError(f"{path}: the video has no frames")
    return _VideoSequence(path, fps, count)


def parse_source(text: str, base: Path, where: str) -> StreamSpec | Path:
    """One camera's source string → a StreamSpec (RTSP, HTTP, V4L2) or a video file path
    (relative paths against ``base``); an unsupported URL scheme is a PatriotError."""
    match = _V4L2_URL.match(text)
    if match:
        number = match.group("number")
        device: str | int = int(number) if number is not None else (match.group("path") or match.group("dev"))
        return StreamSpec(text, "v4l2", device)
    scheme = _URL_SCHEME.match(text)
    if scheme:
        if scheme.group("scheme").lower() in _STREAM_SCHEMES:
            rest = text[scheme.end() :]
            if not rest or rest.startswith("/"):
                raise PatriotError(f"{where}: {text!r} has no host")
            return StreamSpec(text, "ffmpeg")
        raise PatriotError(
            f"{where}: unsupported source {text!r} (use rtsp://, rtsps://, http(s):// for MJPEG, "
            "/dev/videoN or v4l2://N, or a video file)"
        )
    if text.startswith("/dev/"):
        raise PatriotError(f"{where}: {text!r} is not a V4L2 device (use /dev/videoN)")
    path = Path(text)
    return path if path.is_absolute() else base / path


def _read_sources_file(path: Path, cameras: list[Camera]) -> dict[str, StreamSpec | Path]:
    data = read_json(path)
    if not isinstance(data, dict) or not isinstance(data.get("sources"), dict):
        raise PatriotError(f'{path}: expected an object {{"sources": {{"<camera>": "<url>", ...}}}}')
    sources = data["sources"]
    names = {c.name for c in cameras}
    for name, value in sources.items():
        if name not in names:
            known = ", ".join(c.name for c in cameras)
            raise PatriotError(f"{path}: camera {name!r} is not in the camera file ({known})")
        if not isinstance(value, str) or not value.strip():
            raise PatriotError(f"{path}: camera {name!r}: the source must be a non-empty string")
    specs: dict[str, StreamSpec | Path] = {}
    for camera in cameras:
        if camera.name not in sources:
            raise PatriotError(f"camera {camera.name!r} has no source in {path}")
        specs[camera.name] = parse_source(
            sources[camera.name].strip(), path.parent, f"{path}: camera {camera.name!r}"
        )
    return specs


def _open_streams(
    streams: dict[str, StreamSpec], cameras: dict[str, Camera], open_timeout_s: float, read_timeout_s: float
) -> dict[str, Any]:
    """Open every stream and check its resolution; all of them, or a PatriotError for the first
    that fails (the ones already open are released).

    One after another: OpenCV's FFmpeg back end opens one capture at a time anyway.
    """
    captures: dict[str, Any] = {}
    try:
        for name, spec in streams.items():
            camera = cameras[name]
            capture = open_stream(spec, camera.width, camera.height, open_timeout_s, read_timeout_s)
            if capture is None:
                within = "" if spec.backend == "v4l2" else f" (within {open_timeout_s:g} s)"
                raise PatriotError(f"camera {name!r}: cannot open {spec.url}{within}")
            captures[name] = capture
            size = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
            if size != (camera.width, camera.height):
                raise PatriotError(
                    f"camera {name!r}: {spec.url} sends {size[0]}×{size[1]} frames but the camera is "
                    f"{camera.width}×{camera.height}"
                )
    except PatriotError:
        for capture in captures.values():
            capture.release()
        raise
    return captures
