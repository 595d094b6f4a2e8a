"""patriot show: overlays put the marks where the labels say, contact sheets tile them."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from patriot.errors import PatriotError
from patriot.synth.overlay import (
    OCCLUDED_COLOR,
    VISIBLE_COLOR,
    contact_sheet,
    draw_annotations,
    write_overlays,
)

CATEGORIES = {1: {"id": 1, "name": "fa18", "skeleton": [[1, 2]]}}


def test_keypoints_are_drawn_at_their_sub_pixel_position_in_their_visibility_colour():
    image = np.zeros((120, 160, 3), np.uint8)
    keypoints = [40.25, 30.5, 2, 100.0, 80.75, 1] + [0.0, 0.0, 0.0] * 15
    annotation = {
        "id": 1,
        "category_id": 1,
        "bbox": [20, 20, 100, 70],
        "keypoints": keypoints,
        "asset_id": "AC1",
    }
    out = draw_annotations(image, [annotation], CATEGORIES)
    assert tuple(out[30, 40]) == VISIBLE_COLOR and tuple(out[31, 40]) == VISIBLE_COLOR  # filled disc
    ring = out[76:86, 95:106].reshape(-1, 3)
    assert any(tuple(p) == OCCLUDED_COLOR for p in ring) and tuple(out[81, 100]) != OCCLUDED_COLOR  # hollow
    assert (out[0:5, :] == 0).all() and image.sum() == 0  # nothing drawn far away; input untouched


def test_contact_sheet_tiles_in_a_grid():
    tiles = [np.full((90, 160, 3), i * 20, np.uint8) for i in range(5)]
    sheet = contact_sheet(tiles, columns=3, width=320)
    assert sheet.shape == (2 * 180, 3 * 320, 3)
    assert sheet[10, 330, 0] == 20 and sheet[190, 330, 0] == 80 and sheet[190, 700, 0] == 0


def test_write_overlays_of_a_tiny_dataset(tmp_path):
    root = tmp_path / "data"
    (root / "frames" / "cam").mkdir(parents=True)
    cv2.imwrite(str(root / "frames" / "cam" / "000000.png"), np.zeros((60, 80, 3), np.uint8))
    document = {
        "images": [
            {
                "id": 1,
                "file_name": "frames/cam/000000.png",
                "width": 80,
                "height": 60,
                "camera": "cam",
                "frame": 0,
            }
        ],
        "annotations": [
            {"id": 1, "image_id": 1, "category_id": 1, "bbox": [10, 10, 20, 20], "keypoints": []}
        ],
        "categories": list(CATEGORIES.values()),
    }
    (root / "annotations.json").write_text(json.dumps(document))
    assert write_overlays(root, tmp_path / "out", limit=5, progress=False) == 1
    assert (tmp_path / "out" / "images" / "cam_000000.png").exists() and (
        tmp_path / "out" / "sheet_000.png"
    ).exists()
    with pytest.raises(PatriotError, match=r"no annotations\.json"):
        write_overlays(tmp_path / "out", tmp_path / "out2", progress=False)
