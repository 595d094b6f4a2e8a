"""Fuzzed COCO exports: `patriot import` either writes a complete dataset of strict JSON or raises
one PatriotError and leaves no output directory (and no temporary beside it)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from hypothesis import given

from patriot.assets import load_aircraft
from patriot.errors import PatriotError
from patriot.footage.coco_import import import_coco
from patriot.geometry.camera import Camera, look_at_rotation, save_cameras
from patriot.outputs import MARKER
from tests.strategies import near_valid_or_arbitrary

NAMES = list(load_aircraft("fa18").keypoint_names)


def valid_export() -> dict:
    """Two 64×48 images of camera cam_a with one labelled F/A-18 each (five keypoints, a pose)."""
    images, annotations = [], []
    for k in range(2):
        images.append({"id": k + 1, "file_name": f"shot_{k:04d}.png", "width": 64, "height": 48})
        annotations.append(
            {"id": 100 + k, "image_id": k + 1, "category_id": 7, "bbox": [3.5, 4.5, 50, 30],
             "keypoints": [10.5, 12.5, 2, 20.0, 14.0, 1, 0, 0, 0, 40.5, 30.5, 2, 33.0, 20.0, 2],
             "area": 1500, "iscrowd": 0, "pose": {"x": 250.0 + k, "y": 1.0, "yaw_deg": 30.0}, "asset_id": "AC9"}
        )  # fmt: skip
    return {
        "images": images,
        "annotations": annotations,
        "categories": [{"id": 7, "name": "fa18", "keypoints": NAMES[:5]}, {"id": 8, "name": "unused"}],
    }


VALID = valid_export()


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    """The camera file and the images directory of :data:`VALID`."""
    root = tmp_path_factory.mktemp("export")
    position = np.array([190.0, -27.0, 31.0])
    R = look_at_rotation(position, np.array([250.0, 0.0, 0.0]))
    camera = Camera("cam_a", 64, 48, [[60, 0, 31.5], [0, 60, 23.5], [0, 0, 1]], np.zeros(5), R, -R @ position)
    save_cameras(root / "cameras.json", [camera])
    (root / "cam_a").mkdir()
    for image in VALID["images"]:
        cv2.imwrite(str(root / "cam_a" / image["file_name"]), np.full((48, 64, 3), 90, np.uint8))
    return root


def strict_json(text: str):
    """Parse JSON text refusing NaN and infinities, which are not JSON."""

    def refuse(constant: str):
        raise AssertionError(f"the output holds {constant}, which is not JSON")

    return json.loads(text, parse_constant=refuse)


def import_or_refuse(document, sources, work) -> bool:
    """Run the importer on ``document``; True when it wrote a complete dataset, False when it
    refused with a one-line PatriotError and wrote nothing."""
    labels = work / "labels.json"
    labels.write_text(json.dumps(document))
    out = work / "out"
    try:
        import_coco(labels, sources / "cameras.json", sources / "cam_a", out, progress=False)
    except PatriotError as exc:
        assert "\n" not in str(exc)
        assert sorted(p.name for p in work.iterdir()) == ["labels.json"]  # no output, no temporary
        return False
    assert sorted(p.name for p in work.iterdir()) == ["labels.json", "out"]
    assert (out / MARKER).is_file()
    assert [c["name"] for c in strict_json((out / "cameras.json").read_text())["cameras"]] == ["cam_a"]
    dataset = strict_json((out / "annotations.json").read_text())
    for image in dataset["images"]:
        assert (out / image["file_name"]).is_file()
    if (out / "truth.jsonl").exists():
        for line in (out / "truth.jsonl").read_text().splitlines():
            strict_json(line)
    return True


def test_the_unmutated_export_imports(sources, tmp_path):
    assert import_or_refuse(VALID, sources, tmp_path)


@given(near_valid_or_arbitrary(VALID))
def test_a_mutated_export_is_imported_whole_or_refused_without_output(sources, tmp_path_factory, document):
    import_or_refuse(document, sources, tmp_path_factory.mktemp("import"))
