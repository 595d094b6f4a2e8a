"""A rendered (or imported) dataset directory, read frame by frame (SPEC 3 layout).

``DIR/cameras.json``, ``DIR/frames/<camera>/<frame:06d>.png``, ``DIR/truth.jsonl`` and the COCO
keypoints file ``DIR/annotations.json``. Everything is validated on open, so a truncated or
malformed dataset is one clear error before any pipeline runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from patriot.errors import PatriotError
from patriot.geometry.camera import Camera, load_cameras
from patriot.io import read_json, read_jsonl
from patriot.records import PosesRecord


@dataclass
class TrueKeypoints:
    """One asset's labelled keypoints in one camera image (from the COCO annotations).

    xy: (17, 2) float pixels; visibility: (17,) int, 0 outside the image, 1 occluded, 2 visible.
    """

    asset_id: str
    class_name: str
    camera: str
    xy: np.ndarray
    visibility: np.ndarray
    bbox: np.ndarray  # (4,) x, y, w, h in pixels (visible-mesh box)


@dataclass
class TrueBox:
    """One asset's labelled box in one camera image (from the COCO annotations, every class).

    bbox: (4,) [x0, y0, x1, y1] pixels of the visible mesh; amodal: (4,) the same for the whole
    projected mesh clipped to the image (None when the file has none): where the two differ, an
    occluder (or the image border) cut the visible box.
    """

    asset_id: str
    class_name: str
    camera: str
    bbox: np.ndarray
    amodal: np.ndarray | None = None


def _corners(xywh: Any) -> np.ndarray:
    x, y, w, h = (float(v) for v in xywh)
    return np.array([x, y, x + w, y + h])


@dataclass
class FrameSet:
    """Everything seen at one time step: each camera's image (path, or decoded frame for video
    input) and, for a labelled dataset, its annotations and the truth."""

    frame: int
    t: float
    image_paths: dict[str, Path]
    keypoints: list[TrueKeypoints] = field(default_factory=list)
    truth: PosesRecord | None = None
    boxes: list[TrueBox] = field(default_factory=list)  # every labelled asset's box (people too)
    images: dict[str, np.ndarray] | None = None  # decoded frames (video input); else read from image_paths


class RenderedDataset:
    """A dataset directory opened for reading; ``frames()`` yields :class:`FrameSet` in time order."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        if not self.root.exists():
            raise PatriotError(f"{self.root}: no such directory")
        if not self.root.is_dir():
            raise PatriotError(f"{self.root}: not a dataset directory")
        self.cameras: list[Camera] = load_cameras(self.root / "cameras.json")
        self.camera_by_name = {c.name: c for c in self.cameras}
        truth_path = self.root / "truth.jsonl"
        self.truth: dict[int, PosesRecord] = {}
        if truth_path.exists():
            for line_no, data in enumerate(read_jsonl(truth_path), start=1):
                record = PosesRecord.from_json(data, f"{truth_path}: line {line_no}")
                self.truth[record.frame] = record
        self._load_annotations(self.root / "annotations.json")

    def _load_annotations(self, path: Path) -> None:
        coco = read_json(path)
        self.coco: dict[str, Any] = coco
        if not isinstance(coco, dict):
            raise PatriotError(f"{path}: expected a COCO object")
        for key in ("images", "annotations", "categories"):
            if not isinstance(coco.get(key), list):
                raise PatriotError(f"{path}: missing COCO list {key!r}")
        categories = {c["id"]: c for c in coco["categories"]}
        self.categories: dict[int, dict[str, Any]] = categories
        images: dict[int, dict[str, Any]] = {}
        frames: dict[int, FrameSet] = {}
        for image in coco["images"]:
            try:
                camera, frame = image["camera"], int(image["frame"])
                file_name = image["file_name"]
            except (KeyError, TypeError, ValueError):
                raise PatriotError(
                    f"{path}: image {image.get('id')!r} lacks camera/frame/file_name"
                ) from None
            if camera not in self.camera_by_name:
                raise PatriotError(f"{path}: image {image.get('id')!r} names unknown camera {camera!r}")
            images[image["id"]] = image
            frame_set = frames.setdefault(frame, FrameSet(frame, float(image.get("t", 0.0)), {}))
            frame_set.image_paths[camera] = self.root / file_name
        for annotation in coco["annotations"]:
            image = images.get(annotation.get("image_id"))
            if image is None:
                raise PatriotError(f"{path}: annotation {annotation.get('id')!r} names an unknown image")
            category = categories.get(annotation.get("category_id"))
            if category is None:
                raise PatriotError(f"{path}: annotation {annotation.get('id')!r} has an unknown category_id")
            if "bbox" in annotation:
                amodal = annotation.get("amodal_bbox")
                try:
                    frames[int(image["frame"])].boxes.append(
                        TrueBox(
                            asset_id=str(annotation.get("asset_id", annotation.get("id"))),
                            class_name=category["name"],
                            camera=image["camera"],
                            bbox=_corners(annotation["bbox"]),
                            amodal=None if amodal is None else _corners(amodal),
                        )
                    )
                except (TypeError, ValueError):
                    raise PatriotError(
                        f"{path}: annotation {annotation.get('id')!r} has a malformed bbox"
                    ) from None
            raw = annotation.get("keypoints") or []
            if not raw:
                continue
            triples = np.asarray(raw, dtype=float).reshape(-1, 3)
            frames[int(image["frame"])].keypoints.append(
                TrueKeypoints(
                    asset_id=str(annotation.get("asset_id", annotation.get("id"))),
                    class_name=category["name"],
                    camera=image["camera"],
                    xy=triples[:, :2].copy(),
                    visibility=triples[:, 2].astype(int),
                    bbox=np.asarray(annotation.get("bbox", [0, 0, 0, 0]), dtype=float),
                )
            )
        for frame, frame_set in frames.items():
            frame_set.truth = self.truth.get(frame)
            if frame_set.truth is not None:
                frame_set.t = frame_set.truth.t
        self._frames = [frames[k] for k in sorted(frames)]
        if not self._frames:
            raise PatriotError(f"{path}: the dataset has no images")

    def __len__(self) -> int:
        return len(self._frames)

    def frames(self) -> list[FrameSet]:
        return self._frames
