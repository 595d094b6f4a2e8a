"""Camera readers over playback sources: timing, newest-frame-only, one-line errors, prompt stop."""

from __future__ import annotations

import itertools
import json
import socket
import threading
import time
from pathlib import Path

import pytest

from patriot.errors import PatriotError
from patriot.live.readers import CameraReader
from patriot.live.sources import open_readers, parse_source
from patriot.live.streams import StreamSpec
from tests.live.conftest import frame_number, make_camera, write_dataset, write_video

CAMERAS = [make_camera("pano_2"), make_camera("pano_3")]


class FakeClock:
    """A clock the test moves by hand (seconds since the epoch)."""

    def __init__(self, t: float = 1000.0):
        self.t = t
        self._lock = threading.Lock()

    def __call__(self) -> float:
        with self._lock:
            return self.t

    def set(self, t: float) -> None:
        with self._lock:
            self.t = t


def started(readers: dict[str, CameraReader]) -> dict[str, CameraReader]:
    for reader in readers.values():
        reader.start()
    return readers


def stop_all(readers: dict[str, CameraReader]) -> None:
    for reader in readers.values():
        reader.stop()


def test_dataset_playback_releases_each_frame_at_its_time(tmp_path: Path):
    times = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    root = write_dataset(tmp_path / "r", CAMERAS, times)
    clock = FakeClock(1000.0)
    readers = started(open_readers(root, CAMERAS, realtime=True, clock=clock))
    try:
        for name, reader in readers.items():
            frame = reader.wait_newer(None, 5.0)
            assert frame is not None and frame.camera == name
            assert (frame.index, frame.capture_t) == (0, 1000.0)
            assert frame.image.shape == (48, 64, 3) and frame.image.dtype.name == "uint8"
            assert reader.wait_newer(0, 0.1) is None  # frame 1 is not due yet
        clock.set(1000.2)
        for reader in readers.values():
            frame = reader.wait_newer(0, 5.0)
            assert (frame.index, frame.capture_t, frame_number(frame.image)) == (1, 1000.2, 1)
        clock.set(1000.5)  # frame 2 (t 0.4) is due, frame 3 (t 0.6) is not
        for reader in readers.values():
            frame = reader.wait_newer(1, 5.0)
            assert (frame.index, frame.capture_t) == (2, 1000.4)
        clock.set(1001.0)  # frames 3, 4 and 5 are all due: only the newest is released
        for reader in readers.values():
            frame = reader.wait_newer(2, 5.0)
            assert (frame.index, frame.capture_t) == (5, 1001.0)
            assert reader.wait_newer(5, 5.0) is None  # the dataset has ended
            status = reader.status()
            assert (status.frames, status.dropped, status.ended, status.error) == (4, 2, True, None)
            assert status.last_capture_t == 1001.0
    finally:
        stop_all(readers)


def test_dataset_cameras_share_one_clock_when_looping(tmp_path: Path):
    root = write_dataset(tmp_path / "r", CAMERAS, [0.0, 0.5, 1.0])
    (root / "frames" / "pano_3" / "000000.png").unlink()  # pano_3 starts at frame 1 (t 0.5)
    clock = FakeClock(10.0)
    readers = started(open_readers(root, CAMERAS, realtime=True, loop=True, clock=clock))
    # one pass lasts 1.5 s (the last frame at 1.0 s, plus one interval), the same for both cameras
    schedule = {
        "pano_2": [(10.0, 0), (10.5, 1), (11.0, 2), (11.5, 0), (12.0, 1)],
        "pano_3": [(10.5, 1), (11.0, 2), (12.0, 1)],
    }
    try:
        last: dict[str, int | None] = {name: None for name in readers}
        for t in (10.0, 10.5, 11.0, 11.5, 12.0):
            clock.set(t)
            for name, reader in readers.items():
                due = [index for when, index in schedule[name] if when == t]
                frame = reader.wait_newer(last[name], 5.0 if due else 0.1)
                if due:
                    assert (frame.index, frame.capture_t) == (due[0], t), name
                    last[name] = frame.index
                else:
                    assert frame is None, (name, t, frame.index)
    finally:
        stop_all(readers)


def test_playback_without_realtime_delivers_every_frame_and_loops(tmp_path: Path):
    root = write_dataset(tmp_path / "r", CAMERAS[:1], [0.0, 0.1, 0.2])
    readers = started(open_readers(root, CAMERAS[:1], realtime=False, loop=True))
    reader = readers["pano_2"]
    try:
        seen, index = [], None
        for _ in range(7):
            frame = reader.wait_newer(index, 5.0)
            assert frame is not None
            seen.append(frame.index)
            index = frame.index
        assert seen == [0, 1, 2, 0, 1, 2, 0]
        assert reader.status().dropped == 0
    finally:
        stop_all(readers)


def test_playback_without_realtime_makes_every_step_however_long_each_one_takes(tmp_path: Path):
    """Played without realtime, a frame is released when the previous one is taken and waits for
    the next step: a consumer slower than the assembler's ``stale_after_s`` still gets every
    frame of every camera, in order, and no camera is reported stale."""
    from patriot.live.steps import StepAssembler

    root = write_dataset(tmp_path / "r", CAMERAS, [0.0, 0.1, 0.2, 0.3])
    clock = FakeClock(1000.0)
    readers = started(open_readers(root, CAMERAS, realtime=False, clock=clock))
    assembler = StepAssembler(readers, stale_after_s=1.0, clock=clock)
    try:
        frames = []
        deadline = time.monotonic() + 20.0
        while len(frames) < 4 and time.monotonic() < deadline:
            step = assembler.next_step()
            if step is None:
                time.sleep(0.005)
                continue
            assert not any(camera.stale for camera in step.cameras)
            assert set(step.frames) == {c.name for c in CAMERAS}
            frames.append(step.frame)
            while step.frame < 3 and any(r.peek().index == step.frame for r in readers.values()):
                time.sleep(0.005)  # the next frames are released (stamped now) ...
            clock.set(clock() + 3.0)  # ... and the step takes three times stale_after_s
        assert frames == [0, 1, 2, 3]
    finally:
        stop_all(readers)


def test_slow_consumer_gets_the_newest_frame_and_drops_never_a_backlog(tmp_path: Path):
    times = [0.02 * i for i in range(30)]
    root = write_dataset(tmp_path / "r", CAMERAS[:1], times)
    reader = started(open_readers(root, CAMERAS[:1], realtime=True))["pano_2"]
    try:
        seen = []
        deadline = time.monotonic() + 10
        while not reader.status().ended and time.monotonic() < deadline:
            time.sleep(0.15)  # a consumer far slower than the 50 fps source
            frame = reader.latest()
            if frame is not None:
                seen.append(frame.index)
        final = reader.latest()
        status = reader.status()
        assert status.ended and final.index == 29  # the newest frame, not the oldest unread
        assert len(seen) < 15 and max(b - a for a, b in itertools.pairwise(seen)) > 1
        taken = len(set(seen) | {final.index})  # every frame is either taken or dropped, once
        assert status.dropped >= 15 and status.dropped == len(times) - taken
    finally:
        reader.stop()


def test_a_played_dataset_decodes_only_the_frames_a_consumer_takes(tmp_path: Path, monkeypatch):
    import cv2

    from patriot.live import playback

    times = [0.02 * i for i in range(20)]
    root = write_dataset(tmp_path / "r", CAMERAS[:1], times)
    reader = open_readers(root, CAMERAS[:1], realtime=True)["pano_2"]
    reads: list[str] = []
    real_imread = cv2.imread
    monkeypatch.setattr(playback.cv2, "imread", lambda path, *a: reads.append(path) or real_imread(path, *a))
    reader.start()
    try:
        deadline = time.monotonic() + 10
        while not reader.status().ended and time.monotonic() < deadline:
            time.sleep(0.05)
        assert reader.status().frames > 0 and reads == []  # released, never decoded
        frame = reader.latest()
        assert frame.index == 19 and frame_number(frame.image) == 19
        assert frame_number(frame.image) == 19 and len(reads) == 1  # decoded once, on first use
    finally:
        reader.stop()


def test_video_folder_plays_each_video_at_its_frame_rate(tmp_path: Path):
    folder = tmp_path / "videos"
    for camera in CAMERAS:
        write_video(folder / f"{camera.name}.mp4", camera, frames=5, fps=20.0)
    clock = FakeClock(50.0)
    readers = started(open_readers(folder, CAMERAS, realtime=True, clock=clock))
    try:
        for step in range(5):
            clock.set(50.0 + step / 20.0)
            for reader in readers.values():
                frame = reader.wait_newer(None if step == 0 else step - 1, 5.0)
                assert (frame.index, frame_number(frame.image)) == (step, step)
                assert frame.capture_t == pytest.approx(50.0 + step / 20.0)
    finally:
        stop_all(readers)


def test_stop_joins_promptly(tmp_path: Path):
    root = write_dataset(tmp_path / "r", CAMERAS, [0.0, 3600.0])
    for realtime in (True, False):  # waiting for a due time / waiting for the consumer
        readers = started(open_readers(root, CAMERAS, realtime=realtime))
        for reader in readers.values():
            assert reader.wait_newer(None, 5.0).index == 0
        t = time.monotonic()
        stop_all(readers)
        assert time.monotonic() - t < 1.0
        assert not any(r._thread.is_alive() for r in readers.values())
        assert not any(t.name.startswith("reader-") for t in threading.enumerate())


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sources_file(tmp_path: Path, sources: dict) -> Path:
    path = tmp_path / "S.json"
    path.write_text(json.dumps({"sources": sources}))
    return path


def one_line_error(source, cameras=CAMERAS, **kwargs) -> str:
    started_before = threading.active_count()
    with pytest.raises(PatriotError) as info:
        open_readers(source, cameras, **kwargs)
    message = str(info.value)
    assert "\n" not in message and message
    assert threading.active_count() == started_before  # no thread was left behind
    return message


def test_errors_are_one_line_and_name_the_problem(tmp_path: Path):
    url = "rtsp://127.0.0.1:8554/pano_2"
    root = write_dataset(tmp_path / "r", CAMERAS[:1], [0.0])
    assert "no such file or folder" in one_line_error(tmp_path / "nowhere")
    assert "frames/pano_3: missing" in one_line_error(root)
    message = one_line_error(sources_file(tmp_path, {"pano_2": url, "pano_3": url, "pano_9": url}))
    assert "camera 'pano_9' is not in the camera file" in message
    message = one_line_error(sources_file(tmp_path, {"pano_2": url}))
    assert message == f"camera 'pano_3' has no source in {tmp_path / 'S.json'}"
    for bad in ("udp://127.0.0.1:5000", "ftp://host/x", "rtsp://", "/dev/sda"):
        message = one_line_error(sources_file(tmp_path, {"pano_2": url, "pano_3": bad}))
        assert "camera 'pano_3'" in message and repr(bad) in message
    message = one_line_error(sources_file(tmp_path, {"pano_2": "nothing.mp4", "pano_3": url}))
    assert "nothing.mp4: no such video file" in message
    (tmp_path / "S2.json").write_text('{"pano_2": "x"}')
    assert "expected an object" in one_line_error(tmp_path / "S2.json")
    (tmp_path / "notes.txt").write_text("x")
    assert "expected a rendered dataset folder" in one_line_error(tmp_path / "notes.txt")


def test_unreachable_stream_is_an_error_at_open(tmp_path: Path):
    port = closed_port()
    source = sources_file(
        tmp_path, {"pano_2": f"rtsp://127.0.0.1:{port}/pano_2", "pano_3": f"http://127.0.0.1:{port}/x.mjpg"}
    )
    t = time.monotonic()
    message = one_line_error(source, open_timeout_s=2.0)
    assert time.monotonic() - t < 10
    assert message.startswith("camera 'pano_2': cannot open rtsp://127.0.0.1:")
    no_device = next(f"/dev/video{n}" for n in range(90, 100) if not Path(f"/dev/video{n}").exists())
    source = sources_file(tmp_path, {"pano_2": no_device, "pano_3": f"rtsp://127.0.0.1:{port}/pano_3"})
    assert one_line_error(source) == f"camera 'pano_2': cannot open {no_device}"


def test_resolution_must_match_the_camera_file(tmp_path: Path):
    root = write_dataset(tmp_path / "r", CAMERAS, [0.0])
    bigger = [make_camera("pano_2", 80, 48), make_camera("pano_3")]
    assert "frames are 64×48 but camera 'pano_2' is 80×48" in one_line_error(root, bigger)
    folder = tmp_path / "videos"
    for camera in CAMERAS:
        write_video(folder / f"{camera.name}.mp4", camera, frames=2, fps=10.0)
    message = one_line_error(folder, bigger)
    assert "pano_2.mp4: frames are 64×48 but camera 'pano_2' is 80×48" in message
    message = one_line_error(folder, [make_camera("pano_1")])
    assert "no video for camera 'pano_1'" in message
    message = one_line_error(sources_file(folder, {"pano_2": "pano_2.mp4", "pano_3": "pano_3.mp4"}), bigger)
    assert "pano_2.mp4: frames are 64×48" in message


def test_sources_file_may_name_video_files(tmp_path: Path):
    write_video(tmp_path / "clips" / "a.mp4", CAMERAS[0], frames=3, fps=10.0)
    write_video(tmp_path / "clips" / "b.avi", CAMERAS[1], frames=3, fps=10.0)
    source = sources_file(tmp_path, {"pano_2": "clips/a.mp4", "pano_3": str(tmp_path / "clips" / "b.avi")})
    readers = started(open_readers(source, CAMERAS, realtime=False))
    try:
        for reader in readers.values():
            seen, index = [], None
            while (frame := reader.wait_newer(index, 5.0)) is not None:
                seen.append((frame.index, frame_number(frame.image)))
                index = frame.index
            assert seen == [(0, 0), (1, 1), (2, 2)] and reader.status().ended
    finally:
        stop_all(readers)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("rtsp://10.0.0.11:8554/pano_1", StreamSpec("rtsp://10.0.0.11:8554/pano_1", "ffmpeg")),
        ("rtsps://cam.local/s", StreamSpec("rtsps://cam.local/s", "ffmpeg")),
        ("http://10.0.0.20/video.mjpg", StreamSpec("http://10.0.0.20/video.mjpg", "ffmpeg")),
        ("https://cam/x.mjpg", StreamSpec("https://cam/x.mjpg", "ffmpeg")),
        ("/dev/video2", StreamSpec("/dev/video2", "v4l2", "/dev/video2")),
        ("v4l2://1", StreamSpec("v4l2://1", "v4l2", 1)),
        ("v4l2:///dev/video3", StreamSpec("v4l2:///dev/video3", "v4l2", "/dev/video3")),
        ("clips/a.mp4", Path("/base/clips/a.mp4")),
        ("/data/b.mkv", Path("/data/b.mkv")),
    ],
)
def test_source_kinds(text, expected):
    assert parse_source(text, Path("/base"), "S.json") == expected
