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

import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from patriot.errors import PatriotError
from patriot.geometry.camera import Camera
from patriot.io import read_json, read_jsonl
from patriot.live.playback import FrameSequence, ImageSequence, PlaybackReader, SharedStart, VideoSequence
from patriot.live.readers import CameraReader
from patriot.live.streams import StreamReader, StreamSpec, open_stream

DEFAULT_FPS = 10.0  # a rendered scenario's default frame rate, for frames truth.jsonl does not time
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".m4v", ".webm", ".mpg", ".mpeg", ".ts")
_V4L2_URL = re.compile(r"^(?:v4l2://(?P<number>\d+)|v4l2://(?P<path>/dev/video\d+)|(?P<dev>/dev/video\d+))$")
_URL_SCHEME = re.compile(r"^(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://")
_STREAM_SCHEMES = ("rtsp", "rtsps", "http", "https")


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
    start = SharedStart(clock)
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


def _dataset_sequences(root: Path, cameras: list[Camera]) -> dict[str, FrameSequence]:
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
    sequences: dict[str, FrameSequence] = {}
    for camera in cameras:
        paths = found[camera.name]
        indices = [int(p.stem) for p in paths]
        frame_times = [times.get(i, i / DEFAULT_FPS) - t_first for i in indices]
        folder = str(root / "frames" / camera.name)
        sequences[camera.name] = ImageSequence(paths, indices, frame_times, period, folder)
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


def _video_sequence(path: Path, camera: Camera) -> VideoSequence:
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
    return VideoSequence(path, fps, count)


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
