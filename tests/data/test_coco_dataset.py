"""Training datasets over a SPEC 3 dataset: crops, targets, augmentation, flips, determinism.

The toy dataset paints each keypoint as a dot of its own hue, so the image and the targets can be
checked against each other after any geometric augmentation.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from patriot.data.augment import Augmentation
from patriot.data.coco_dataset import (
    DetectionDataset,
    KeypointCropDataset,
    YawCropDataset,
    flip_permutation,
    load_coco,
    ray_azimuth_deg,
)
from patriot.data.codecs import HeatmapCodec, YawBinCodec
from patriot.data.crops import apply_affine, crop_affine, invert_affine, warp_crop
from patriot.errors import PatriotError
from patriot.records import wrap_deg
from tests.models.tiny import toy_dataset

GEOMETRY_ONLY = Augmentation(
    scale=(0.7, 1.3),
    shift=0.15,
    rotation_deg=25,
    flip=0.5,
    brightness=0,
    contrast=0,
    saturation=0,
    blur=0,
    noise=0,
)


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    return load_coco(toy_dataset(tmp_path_factory.mktemp("toy") / "ds"))


def test_crop_affine_moves_a_dot_where_the_affine_says():
    image = np.zeros((200, 300, 3), np.uint8)
    dot = np.array([181.25, 73.5])
    cv2.circle(image, tuple(np.round(dot * 16).astype(int)), 3 * 16, (255, 255, 255), -1, cv2.LINE_AA, 4)
    for rotation, flip in ((0, False), (30, False), (-20, True)):
        affine = crop_affine(np.array([170.0, 80.0]), np.array([60.0, 60.0]), (96, 96), rotation, flip)
        crop = warp_crop(image, affine, (96, 96))[..., 0].astype(float)
        crop[crop < 5] = 0
        moments = cv2.moments(crop)
        centroid = np.array([moments["m10"] / moments["m00"], moments["m01"] / moments["m00"]])
        np.testing.assert_allclose(centroid, apply_affine(affine, dot), atol=0.15)
        np.testing.assert_allclose(
            apply_affine(invert_affine(affine), apply_affine(affine, dot)), dot, atol=1e-9
        )


def test_flip_permutation_swaps_the_keypoint_files_pairs(fa18):
    permutation = flip_permutation(list(fa18.keypoint_names))
    names = fa18.keypoint_names
    for i, j in enumerate(permutation):
        expected = names[i].replace("left", "@").replace("right", "left").replace("@", "right")
        assert names[j] == expected
    assert sorted(permutation) == list(range(len(names)))


def _hue_at(image_bgr: np.ndarray, xy: np.ndarray) -> float:
    x, y = np.round(xy).astype(int)
    return float(cv2.cvtColor(image_bgr[y : y + 1, x : x + 1], cv2.COLOR_BGR2HSV)[0, 0, 0])


def test_keypoint_crops_match_their_targets_under_augmentation(toy):
    codec = HeatmapCodec((128, 128), 4, 2.0)
    dataset = KeypointCropDataset(toy, codec, augmentation=GEOMETRY_ONLY, seed=3)
    flips = flip_permutation(dataset.keypoint_names)
    hues = 180 * np.arange(17) / 17
    checked, flipped = 0, 0
    for index in range(len(dataset)):
        sample = dataset[(1, index)]
        crop_xy, _ = codec.decode(sample["heatmaps"].numpy(), "dark")
        affine = sample["affine"].numpy()
        truth = sample["keypoints"].numpy()
        was_flipped = np.linalg.det(affine[:, :2]) < 0
        flipped += was_flipped
        source = flips if was_flipped else np.arange(17)
        # the target of slot k is where the original keypoint source[k] went through the affine
        weights = sample["weights"].numpy()
        expected = apply_affine(affine, truth[source, :2])
        in_crop = (weights > 0) & (expected >= 0).all(axis=1) & (expected <= 127).all(axis=1)
        np.testing.assert_allclose(crop_xy[in_crop], expected[in_crop], atol=0.05)
        image = (sample["image"].numpy().transpose(1, 2, 0)[..., ::-1] * 255).astype(np.uint8).copy()
        for k in np.flatnonzero(weights):
            original = truth[source[k], :2]
            others = np.delete(truth[:, :2], source[k], axis=0)
            inside = (expected[k] >= 3).all() and (expected[k] < 125).all()
            if inside and np.linalg.norm(others - original, axis=1).min() > 5:  # dots 2 px in radius
                hue_difference = abs(_hue_at(image, expected[k]) - hues[source[k]])
                assert min(hue_difference, 180 - hue_difference) < 6
                checked += 1
    assert checked >= 20 and flipped >= 1


def test_samples_are_a_function_of_seed_epoch_and_index(toy):
    codec = HeatmapCodec((64, 64), 4, 2.0)
    dataset = KeypointCropDataset(toy, codec, augmentation=Augmentation(), seed=5)
    a, b, c = dataset[(2, 1)], dataset[(2, 1)], dataset[(3, 1)]
    assert all(torch_equal(a[k], b[k]) for k in ("image", "heatmaps", "affine"))
    assert not torch_equal(a["image"], c["image"])


def torch_equal(x, y) -> bool:
    return bool((x == y).all())


def test_detection_boxes_follow_zoom_and_flip(toy):
    classes = toy.class_names
    dataset = DetectionDataset(toy, classes, min_size=180, max_size=320, augmentation=GEOMETRY_ONLY, seed=1)
    tractor = classes.index("tractor") + 1
    seen = 0
    for index in range(len(dataset)):
        image, target = dataset[(0, index)]
        assert image.shape[1:] == (180, 320)
        rgb = (image.numpy().transpose(1, 2, 0) * 255).astype(np.uint8)
        orange = np.abs(rgb.astype(int) - [240, 140, 30]).max(axis=2) < 25  # the tractor's paint
        for box, label in zip(target["boxes"].numpy(), target["labels"].numpy(), strict=True):
            if label != tractor:
                continue
            x0, y0, x1, y1 = box
            inside = orange[int(y0) : int(np.ceil(y1)) + 1, int(x0) : int(np.ceil(x1)) + 1]
            assert inside.sum() > 0.8 * orange.sum() > 0
            seen += 1
    assert seen >= 2


def test_yaw_targets_add_back_to_the_true_yaw(toy):
    codec = YawBinCodec(8, 0.5)
    dataset = YawCropDataset(
        toy, codec, input_size=64, augmentation=Augmentation(flip=0, rotation_deg=0), seed=2
    )
    for index in range(len(dataset)):
        sample = dataset[(0, index)]
        ann = dataset.annotations[index]
        camera = toy.cameras[toy.images[ann["image_id"]]["camera"]]
        centre = apply_affine(invert_affine(sample["affine"].numpy()), np.array([31.5, 31.5]))
        yaw = wrap_deg(sample["yaw_rel"] + ray_azimuth_deg(camera, centre))
        assert abs(wrap_deg(yaw - ann["pose"]["yaw_deg"])) < 1e-6
        decoded, _ = codec.decode(np.eye(8)[sample["label"]] * 9, sample["offset"].numpy())
        assert abs(wrap_deg(decoded[0] - sample["yaw_rel"])) < 1e-4


def test_bad_dataset_is_one_line_error(tmp_path):
    with pytest.raises(PatriotError, match=r"annotations\.json: no such file"):
        load_coco(tmp_path)
    (tmp_path / "annotations.json").write_text(
        '{"images": [], "annotations": [{"id": 1, "image_id": 9}], "categories": []}'
    )
    with pytest.raises(PatriotError, match="annotation 1 names an unknown image_id"):
        load_coco(tmp_path)
