"""`patriot track` on video files (one per camera), and the errors for bad or truncated videos."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from patriot.cli import main
from patriot.data.rendered import RenderedDataset
from patriot.data.video import VideoSource
from patriot.errors import PatriotError
from tests.egl import skip_without_egl
from tests.models.tiny import write_tiny_weights


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    out = tmp_path_factory.mktemp("render") / "clip"
    argv = ["render", "two-aircraft-occlusion", "--out", str(out), "--scale", "0.1", "--max-frames", "3"]
    skip_without_egl()
    assert main([*argv, "--cameras", "pano_2", "pano_3", "--quiet"]) == 0
    return out


def write_videos(clip: Path, out: Path, drop_last_of: str | None = None) -> list[Path]:
    """Each camera's rendered frames as an MJPG .avi named after the camera."""
    dataset = RenderedDataset(clip)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for camera in dataset.cameras:
        path = out / f"{camera.name}.avi"
        writer = cv2.VideoWriter(
            str(path), cv2.VideoWriter_fourcc(*"MJPG"), 5.0, (camera.width, camera.height)
        )
        frames = [f.image_paths[camera.name] for f in dataset.frames()]
        if camera.name == drop_last_of:
            frames = frames[:-1]
        for image_path in frames:
            writer.write(cv2.imread(str(image_path)))
        writer.release()
        paths.append(path)
    return paths


def test_video_frames_match_the_rendered_images(clip, tmp_path):
    dataset = RenderedDataset(clip)
    source = VideoSource(write_videos(clip, tmp_path), dataset.cameras)
    frames = list(source.frames())
    assert len(frames) == len(dataset) == 3 and source.fps == 5.0
    assert frames[2].t == pytest.approx(0.4)
    original = cv2.imread(str(dataset.frames()[1].image_paths["pano_2"])).astype(float)
    assert abs(frames[1].images["pano_2"].astype(float) - original).mean() < 3.0  # MJPG is lossy


def test_track_runs_on_videos(clip, tmp_path):
    weights = write_tiny_weights(tmp_path / "weights")
    videos = write_videos(clip, tmp_path / "videos")
    out = tmp_path / "poses.jsonl"
    argv = ["track", *map(str, videos), "--cameras", str(clip / "cameras.json"), "--pipeline", "hrnet"]
    argv += ["--checkpoint", str(weights / "hrnet.pt"), "--detector-checkpoint", str(weights / "detector.pt")]
    assert main([*argv, "--out", str(out)]) == 0
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert [line["frame"] for line in lines] == [0, 1, 2]


def test_truncated_video_is_a_one_line_error_and_writes_nothing(clip, tmp_path, capsys):
    videos = write_videos(clip, tmp_path / "videos", drop_last_of="pano_3")
    out = tmp_path / "poses.jsonl"
    argv = ["track", *map(str, videos), "--cameras", str(clip / "cameras.json"), "--pipeline", "encdec"]
    weights = write_tiny_weights(tmp_path / "weights")
    argv += [
        "--checkpoint",
        str(weights / "encdec.pt"),
        "--detector-checkpoint",
        str(weights / "detector.pt"),
    ]
    assert main([*argv, "--out", str(out)]) == 2
    errors = [
        line for line in capsys.readouterr().err.splitlines() if "error:" in line
    ]  # (and progress bars)
    assert len(errors) == 1 and "pano_3.avi: video ends at frame 2" in errors[0]
    assert not out.exists()


def test_bad_video_inputs_are_named(clip, tmp_path):
    cameras = RenderedDataset(clip).cameras
    stray = tmp_path / "nowhere.avi"
    stray.write_bytes(b"not a video")
    with pytest.raises(PatriotError, match="name the file after its camera"):
        VideoSource([stray], cameras)
    broken = tmp_path / "pano_2.avi"
    broken.write_bytes(b"not a video")
    with pytest.raises(PatriotError, match="cannot open as a video"):
        VideoSource([broken], cameras)
    with pytest.raises(PatriotError, match="oracle pipeline reads labels"):
        raise_from_cli(["track", str(broken), "--cameras", str(clip / "cameras.json"), "--out", "x.jsonl"])


def raise_from_cli(argv: list[str]) -> None:
    from patriot.cli import build_parser

    args = build_parser().parse_args(argv)
    args.run(args)
