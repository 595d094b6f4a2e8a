"""Warming a pipeline up before the live run's clock starts.

A network's first pass (oneDNN kernel selection per input shape, allocator growth) and the first
calls of JIT-compiled code take many times a normal step. Run live, that first step's latency would
be the run's worst and a played recording would lose its opening seconds to it. So the pipeline
processes one time step of the cameras' first frames, with a tracker of its own that is then thrown
away, before the playback readers start: a recording's frame 0 (read directly), and for a stream the
first frame it delivers (streams start first; they have no opening to lose).
"""

from __future__ import annotations

import time

import numpy as np

from patriot.data.rendered import FrameSet
from patriot.geometry.camera import Camera
from patriot.live.loop import LabelledFrames
from patriot.live.playback import PlaybackReader
from patriot.live.readers import CameraReader
from patriot.pipelines.base import Pipeline
from patriot.pipelines.runner import default_tracker, process_step


def first_images(readers: dict[str, CameraReader], timeout_s: float = 10.0) -> dict[str, np.ndarray]:
    """Each camera's first image ((H, W, 3) uint8 BGR): a playback's frame 0, read without starting
    it; a stream's first delivered frame (the stream readers are started here, waiting at most
    ``timeout_s`` in all). A camera with none in time is left out."""
    images: dict[str, np.ndarray] = {}
    streams = {name: reader for name, reader in readers.items() if not isinstance(reader, PlaybackReader)}
    for reader in streams.values():
        reader.start()
    for name, reader in readers.items():
        if isinstance(reader, PlaybackReader):
            image = reader.sequence.read(0)
            if image is not None:
                images[name] = image
    deadline = time.monotonic() + timeout_s
    for name, reader in streams.items():
        frame = reader.wait_newer(None, max(0.0, deadline - time.monotonic()))
        if frame is not None:
            images[name] = frame.image
    return images


def warm_up(
    pipeline: Pipeline,
    cameras: dict[str, Camera],
    images: dict[str, np.ndarray],
    labels: LabelledFrames | None = None,
) -> float:
    """Process one step of ``images`` with a throwaway tracker; returns the seconds it took."""
    start = time.perf_counter()
    if images:
        frame_set = FrameSet(0, 0.0, {}, images=images)
        if labels is not None and labels.by_frame:
            frame_set = labels.labelled(min(labels.by_frame), 0.0, images)
        process_step(frame_set, cameras, pipeline, default_tracker(pipeline), images)
    return time.perf_counter() - start
