"""Camera readers over real RTSP streams (scripts/rtsp_server.py): frames, a lost stream, reconnection."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from patriot.errors import PatriotError
from patriot.live.readers import CameraReader, ReaderStatus
from patriot.live.sources import open_readers
from tests.live.conftest import h264_video, make_camera, require_rtsp_server, write_dataset

FPS = 20
CAMERAS = [make_camera("pano_2", 160, 96), make_camera("pano_3", 160, 96)]


def wait_for(reader: CameraReader, condition: Callable[[ReaderStatus], bool], timeout_s: float) -> float:
    """Seconds until ``condition(reader.status())`` holds; fails after ``timeout_s``."""
    t = time.monotonic()
    while not condition(reader.status()):
        assert time.monotonic() - t < timeout_s, f"after {timeout_s} s: {reader.status()}"
        time.sleep(0.02)
    return time.monotonic() - t


def delivers(reader: CameraReader, frames: int = 3, timeout_s: float = 5.0) -> None:
    """The reader hands out ``frames`` new frames of the camera's size within the timeout."""
    index = None
    deadline = time.monotonic() + timeout_s
    for _ in range(frames):
        frame = reader.wait_newer(index, max(0.0, deadline - time.monotonic()))
        assert frame is not None, f"no new frame within {timeout_s} s: {reader.status()}"
        assert frame.image.shape == (96, 160, 3)
        index = frame.index


@pytest.fixture(scope="module")
def videos(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """H.264 MP4s of a 2 s synthetic render, one per camera, made once for these tests (after
    checking the server's packages, so a machine without them skips here)."""
    require_rtsp_server()
    tmp_path = tmp_path_factory.mktemp("videos")
    root = write_dataset(tmp_path / "render", CAMERAS, [i / FPS for i in range(2 * FPS)])
    return {
        c.name: h264_video(root / "frames" / c.name, tmp_path / f"{c.name}.mp4", FPS, gop=FPS // 2)
        for c in CAMERAS
    }


def test_streams_deliver_survive_a_lost_camera_and_reconnect(tmp_path: Path, videos, rtsp_server):
    streams = rtsp_server(videos)
    source = tmp_path / "S.json"
    source.write_text(json.dumps({"sources": streams.urls}))
    readers = open_readers(source, CAMERAS, read_timeout_s=1.5)
    for reader in readers.values():
        reader.start()
    try:
        for reader in readers.values():
            delivers(reader)
            assert reader.status().connected and reader.status().error is None

        streams.stop("pano_3")
        assert wait_for(readers["pano_3"], lambda s: not s.connected, timeout_s=2.0) < 2.0
        assert "pano_3" in readers["pano_3"].status().error
        delivers(readers["pano_2"])  # the other camera is unaffected

        streams.start("pano_3")
        wait_for(readers["pano_3"], lambda s: s.connected and s.reconnects >= 1, timeout_s=20.0)
        delivers(readers["pano_3"])
        assert readers["pano_3"].status().error is None and readers["pano_2"].status().reconnects == 0
    finally:
        t = time.monotonic()
        for reader in readers.values():
            reader.stop()
        assert time.monotonic() - t < 5.0


def test_a_stalled_stream_counts_as_lost_after_the_read_timeout(tmp_path: Path, videos, rtsp_server):
    streams = rtsp_server({"pano_2": videos["pano_2"]})
    source = tmp_path / "S.json"
    source.write_text(json.dumps({"sources": {"pano_2": streams.urls["pano_2"]}}))
    reader = open_readers(source, CAMERAS[:1], read_timeout_s=1.0)["pano_2"]
    reader.start()
    try:
        delivers(reader)
        streams.pause("pano_2")  # the connection stays open, nothing comes
        assert wait_for(reader, lambda s: not s.connected, timeout_s=4.0) < 4.0
        assert "stalled" in reader.status().error
        streams.resume("pano_2")
        wait_for(reader, lambda s: s.connected and s.reconnects >= 1, timeout_s=20.0)
        delivers(reader)
    finally:
        reader.stop()


def test_wrong_url_is_a_one_line_error_at_open(tmp_path: Path, videos, rtsp_server):
    streams = rtsp_server({"pano_2": videos["pano_2"]})
    wrong = streams.urls["pano_2"].replace("/pano_2", "/no_such_stream")
    source = tmp_path / "S.json"
    source.write_text(json.dumps({"sources": {"pano_2": streams.urls["pano_2"], "pano_3": wrong}}))
    with pytest.raises(PatriotError) as info:
        open_readers(source, CAMERAS, open_timeout_s=5.0)
    assert str(info.value) == f"camera 'pano_3': cannot open {wrong} (within 5 s)"


def test_stream_resolution_must_match_the_camera_file(tmp_path: Path, videos, rtsp_server):
    streams = rtsp_server({"pano_2": videos["pano_2"]})
    source = tmp_path / "S.json"
    source.write_text(json.dumps({"sources": {"pano_2": streams.urls["pano_2"]}}))
    with pytest.raises(PatriotError) as info:
        open_readers(source, [make_camera("pano_2", 320, 192)])
    assert "sends 160×96 frames but the camera is 320×192" in str(info.value)
