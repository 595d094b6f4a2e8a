"""Observability masks and truth keypoints read from a COCO annotations dict (SPEC 3)."""

from __future__ import annotations

import pytest

from patriot.errors import PatriotError
from patriot.evaluation.coco_truth import observable_from_coco, truth_keypoints_from_coco


def annotation(ann_id, image_id, asset_id, visibilities):
    keypoints = []
    for k, v in enumerate(visibilities):
        keypoints += [10.0 * k, 5.0, v]
    return {
        "id": ann_id,
        "image_id": image_id,
        "category_id": 1,
        "asset_id": asset_id,
        "keypoints": keypoints,
        "bbox": [1, 2, 30, 40],
    }


def small_coco():
    five_visible = [2] * 5 + [1] * 6 + [0] * 6
    six_visible = [2] * 6 + [0] * 11
    return {
        "images": [
            {"id": 1, "frame": 0, "camera": "pano_1"},
            {"id": 2, "frame": 0, "camera": "pano_2"},
            {"id": 3, "frame": 1, "camera": "pano_1"},
        ],
        "categories": [{"id": 1, "name": "fa18"}],
        "annotations": [
            annotation(1, 1, "AC101", five_visible),
            annotation(2, 2, "AC101", six_visible),  # a second camera sees six: observable
            annotation(3, 1, "AC102", five_visible),
            annotation(4, 3, "AC102", five_visible),
        ],
    }


def test_observable_needs_min_visible_in_one_camera():
    observable = observable_from_coco(small_coco())
    assert observable == {(0, "AC101"): True, (0, "AC102"): False, (1, "AC102"): False}
    assert observable_from_coco(small_coco(), min_visible=5)[(1, "AC102")] is True


def test_truth_keypoints_confidence_from_visibility():
    pairs = truth_keypoints_from_coco(small_coco())
    frame, keypoints = pairs[0]
    assert frame == 0 and keypoints.camera == "pano_1" and keypoints.asset_id == "AC101"
    assert keypoints.confidence.tolist() == [1.0] * 5 + [0.0] * 12
    assert keypoints.xy[2].tolist() == [20.0, 5.0]
    assert keypoints.box.tolist() == [1.0, 2.0, 31.0, 42.0]
    occluded_too = truth_keypoints_from_coco(small_coco(), include_occluded=True)[0][1]
    assert occluded_too.confidence.sum() == 11


def test_malformed_coco_names_the_field():
    coco = small_coco()
    del coco["annotations"][2]["asset_id"]
    with pytest.raises(PatriotError, match=r"annotations\[2\]: missing or unknown 'asset_id'"):
        observable_from_coco(coco)
    with pytest.raises(PatriotError, match=r"annotations\.json: missing"):
        observable_from_coco({"images": []})
