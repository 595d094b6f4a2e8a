"""Live-input fixtures: tiny synthetic datasets and videos written into tmp_path."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from patriot.geometry.camera import Camera, save_cameras


def make_camera(name: str, width: int = 64, height: int = 48) -> Camera:
    """A small valid pinhole camera (the readers only use its name and size)."""
    K = [[50.0, 0.0, width / 2], [0.0, 50.0, height / 2], [0.0, 0.0, 1.0]]
    return Camera(name, width, height, K=K, dist=np.zeros(5), R=np.eye(3), t=np.zeros(3))


def frame_image(camera: Camera, index: int) -> np.ndarray:
    """A (H, W, 3) uint8 BGR image whose grey level encodes the frame number (10 per frame)."""
    return np.full((camera.height, camera.width, 3), (10 * index) % 250, np.uint8)


def frame_number(image: np.ndarray) -> int:
    """The frame number :func:`frame_image` encoded (robust to lossy video coding)."""
    return round(float(np.median(image)) / 10)


def write_dataset(root: Path, cameras: list[Camera], times: list[float]) -> Path:
    """A rendered-dataset layout: cameras.json, frames/<camera>/<frame:06d>.png, truth.jsonl."""
    root.mkdir(parents=True, exist_ok=True)
    save_cameras(root / "cameras.json", cameras)
    for camera in cameras:
        folder = root / "frames" / camera.name
        folder.mkdir(parents=True, exist_ok=True)
        for index in range(len(times)):
            cv2.imwrite(str(folder / f"{index:06d}.png"), frame_image(camera, index))
    lines = [json.dumps({"frame": i, "t": t, "camera": None, "assets": []}) for i, t in enumerate(times)]
    (root / "truth.jsonl").write_text("\n".join(lines) + "\n")
    return root


def write_video(path: Path, camera: Camera, frames: int, fps: float) -> Path:
    """An MPEG-4 (mp4v) video of :func:`frame_image` frames, written with OpenCV."""
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (camera.width, camera.height))
    assert writer.isOpened(), f"OpenCV cannot write {path}"
    for index in range(frames):
        writer.write(frame_image(camera, index))
    writer.release()
    return path
