"""Streams: RTSP, HTTP (MJPEG) and V4L2 through OpenCV's ``cv2.VideoCapture``, reopened with back-off.

A stream reader that loses its stream (it ends, errors or stalls past the read timeout) shows
``connected=False`` and the error, then reopens it after 0.5 s, doubling the wait up to 5 s while
it keeps failing; each successful reopening counts in ``reconnects``. Other cameras are unaffected.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2

from patriot.geometry.camera import Camera
from patriot.live.readers import CameraReader, Clock

BACKOFF_FIRST_S = 0.5
BACKOFF_MAX_S = 5.0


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
