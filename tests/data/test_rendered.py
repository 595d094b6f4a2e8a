"""Reading a dataset directory frame by frame, and its errors."""

from __future__ import annotations

import json

import pytest

from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from tests.label_dataset import write_label_dataset


def straight(t: float) -> tuple[float, float, float]:
    return (100.0 + 2.0 * t, 10.0, 30.0)


def test_frames_keypoints_and_truth(tmp_path, rig):
    root = write_label_dataset(tmp_path / "ds", rig[:5], {"AC1": straight}, frames=3)
    dataset = RenderedDataset(root)
    assert len(dataset) == 3
    frame = dataset.frames()[2]
    assert frame.frame == 2 and frame.t == pytest.approx(0.4)
    assert set(frame.image_paths) == {c.name for c in rig[:5]}
    assert frame.truth.assets[0].x == pytest.approx(100.8)
    seen = [kp for kp in frame.keypoints if kp.asset_id == "AC1"]
    assert seen and all(kp.xy.shape == (17, 2) for kp in seen)


def test_unknown_camera_is_named(tmp_path, rig):
    root = write_label_dataset(tmp_path / "ds", rig[:2], {"AC1": straight}, frames=1)
    coco = json.loads((root / "annotations.json").read_text())
    coco["images"][0]["camera"] = "nowhere"
    (root / "annotations.json").write_text(json.dumps(coco))
    with pytest.raises(PatriotError, match="unknown camera 'nowhere'"):
        RenderedDataset(root)


def test_truncated_truth_is_named(tmp_path, rig):
    root = write_label_dataset(tmp_path / "ds", rig[:2], {"AC1": straight}, frames=2)
    text = (root / "truth.jsonl").read_text()
    (root / "truth.jsonl").write_text(text[: len(text) - 20])
    with pytest.raises(PatriotError, match=r"truth\.jsonl: line 2"):
        RenderedDataset(root)


def test_missing_directory(tmp_path):
    with pytest.raises(PatriotError, match="no such directory"):
        RenderedDataset("/nonexistent/dataset")
    (tmp_path / "file").write_text("x")
    with pytest.raises(PatriotError, match="not a dataset directory"):
        RenderedDataset(tmp_path / "file")
