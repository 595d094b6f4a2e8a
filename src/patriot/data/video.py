"""Frame-synchronised video files, one per camera, read time step by time step.

Each file is named after its camera (``pano_1.mp4``, ``fixed_fwd.avi``, ...) in the camera file.
Frames are decoded with OpenCV (``cv2.VideoCapture``); time is frame index / fps. A file that
cannot be opened, whose size does not match its camera, or that ends before the others (a
truncated recording) is a one-line :class:`PatriotError` naming the file and the frame.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2

from patriot.data.rendered import FrameSet
from patriot.errors import PatriotError
from patriot.geometry.camera import Camera


class VideoSource:
    """Videos opened for reading; ``frames()`` yields one :class:`FrameSet` (with ``images``) per step."""

    def __init__(self, paths: list[Path], cameras: list[Camera]):
        self.camera_by_name = {c.name: c for c in cameras}
        self.paths: dict[str, Path] = {}
        for path in paths:
            path = Path(path)
            if not path.is_file():
                raise PatriotError(f"{path}: no such video file")
            if path.stem not in self.camera_by_name:
                known = ", ".join(self.camera_by_name)
                raise PatriotError(f"{path}: name the file after its camera ({known})")
            if path.stem in self.paths:
                raise PatriotError(f"{path}: a second video for camera {path.stem!r}")
            self.paths[path.stem] = path
        if not self.paths:
            raise PatriotError("no video files given")
        self.fps, self.frame_counts = self._probe()

    def _probe(self) -> tuple[float, dict[str, int]]:
        fps_seen: dict[str, float] = {}
        counts: dict[str, int] = {}
        for name, path in self.paths.items():
            capture = cv2.VideoCapture(str(path))
            try:
                if not capture.isOpened():
                    raise PatriotError(f"{path}: cannot open as a video (unknown format or damaged file)")
                camera = self.camera_by_name[name]
                size = (
                    int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
                    int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
                )
                if size != (camera.width, camera.height):
                    raise PatriotError(
                        f"{path}: frames are {size[0]}×{size[1]} but camera {name!r} is "
                        f"{camera.width}×{camera.height}"
                    )
                fps_seen[name] = float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
                counts[name] = int(capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
            finally:
                capture.release()
        rates = set(round(f, 3) for f in fps_seen.values())
        if len(rates) != 1 or not next(iter(rates)) > 0:
            raise PatriotError(
                f"the videos' frame rates differ or are unknown ({fps_seen}); they must be synchronised"
            )
        return next(iter(fps_seen.values())), counts

    def __len__(self) -> int:
        return max(self.frame_counts.values())

    def frames(self) -> Iterator[FrameSet]:
        captures = {name: cv2.VideoCapture(str(path)) for name, path in self.paths.items()}
        try:
            frame = 0
            while True:
                images, ended = {}, []
                for name, capture in captures.items():
                    ok, image = capture.read()
                    if ok:
                        images[name] = image
                    else:
                        ended.append(name)
                if not images:
                    return
                if ended:
                    name = ended[0]
                    raise PatriotError(
                        f"{self.paths[name]}: video ends at frame {frame} while "
                        f"{', '.join(sorted(images))} go on (truncated recording?)"
                    )
                yield FrameSet(frame, frame / self.fps, dict(self.paths), images=images)
                frame += 1
        finally:
            for capture in captures.values():
                capture.release()
