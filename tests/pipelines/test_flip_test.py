"""Flip testing of the hrnet pipeline: mirrored-crop keypoints map back exactly (OpenCV's mirror is
the reference), and the pipeline's two passes combine as documented."""

from __future__ import annotations

import cv2
import numpy as np
import torch

from patriot.assets import load_aircraft
from patriot.data.coco_dataset import flip_permutation
from patriot.data.codecs import HeatmapCodec
from patriot.models.hrnet import HRNetConfig
from patriot.pipelines.flip_test import merge_estimates, unflip_keypoints
from patriot.pipelines.hrnet import HRNetPipeline

NAMES = list(load_aircraft("fa18").keypoint_names)
PERMUTATION = flip_permutation(NAMES)
SIDE = 64


def _keypoints(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(8, SIDE - 9, size=(len(NAMES), 2)).round()


def test_unflip_matches_opencv_mirror_and_swaps_left_right():
    xy = _keypoints()
    image = np.zeros((SIDE, SIDE, len(NAMES)), np.uint8)
    for j, (x, y) in enumerate(xy.astype(int)):
        image[y, x, j] = 255  # keypoint j marks channel j
    mirrored = cv2.flip(image, 1)
    # what a perfect network sees on the mirror: each keypoint *name* at its mirrored place, so the
    # channel of keypoint j holds the mark of its flip partner
    seen = np.array([np.argwhere(mirrored[..., PERMUTATION[j]].T > 0)[0] for j in range(len(NAMES))], float)
    back, confidence = unflip_keypoints(seen[None], np.arange(len(NAMES))[None], SIDE, PERMUTATION)
    np.testing.assert_allclose(back[0], xy)
    np.testing.assert_array_equal(confidence[0], PERMUTATION)
    left, right = NAMES.index("wingtip_left"), NAMES.index("wingtip_right")
    assert PERMUTATION[left] == right and PERMUTATION[right] == left


def test_merge_averages_agreeing_keypoints_and_keeps_the_confident_one_otherwise():
    a = np.zeros((1, 3, 2))
    b = np.array([[[2.0, 0.0], [10.0, 0.0], [10.0, 0.0]]])
    xy, confidence = merge_estimates(
        a, np.array([[1.0, 0.9, 0.2]]), b, np.array([[1.0, 0.3, 0.8]]), max_disagreement_px=4.0
    )
    np.testing.assert_allclose(xy[0], [[1.0, 0.0], [0.0, 0.0], [10.0, 0.0]])
    np.testing.assert_allclose(confidence[0], [1.0, 0.9, 0.8])


class _MirrorAwareNetwork(torch.nn.Module):
    """Stands in for a trained HRNet: heatmaps of known keypoints, mirrored (and shifted by
    ``mirror_shift`` px) when its input is the mirror image (told apart by a bright left column)."""

    def __init__(self, codec: HeatmapCodec, xy: np.ndarray, mirror_shift: float):
        super().__init__()
        visible = np.ones(len(xy), bool)
        mirror_xy = xy[PERMUTATION].copy()
        mirror_xy[:, 0] = SIDE - 1 - mirror_xy[:, 0] + mirror_shift
        self.direct = torch.from_numpy(codec.encode(xy, visible)[0])
        self.mirrored = torch.from_numpy(codec.encode(mirror_xy, visible)[0])

    def forward(self, batch: torch.Tensor) -> torch.Tensor:
        is_mirror = batch[:, 0, :, -1].mean(-1) > batch[:, 0, :, 0].mean(-1)
        return torch.stack([self.mirrored if m else self.direct for m in is_mirror])


def test_pipeline_flip_test_maps_the_mirror_pass_back_onto_the_direct_one():
    codec = HeatmapCodec((SIDE, SIDE), 4, 2.0)
    xy = _keypoints(1)
    batch = torch.zeros(2, 3, SIDE, SIDE)
    batch[:, :, :, 0] = 1.0  # the marker column (left)
    config = HRNetConfig(num_keypoints=len(NAMES), input_size=(SIDE, SIDE))
    for shift, expected_offset in [(0.0, 0.0), (-2.0, 1.0)]:
        network = _MirrorAwareNetwork(codec, xy, shift)
        pipeline = HRNetPipeline(None, network, config, flip_permutation=PERMUTATION)
        got, confidence = pipeline._crop_keypoints(batch)
        direct = np.repeat(codec.decode(network.direct.numpy()[None])[0], 2, axis=0)
        # a mirror pass shifted by -2 px in mirror coordinates lands +2 px in the crop: mean +1 px
        np.testing.assert_allclose(got[:, :, 0], direct[:, :, 0] + expected_offset, atol=0.05)
        np.testing.assert_allclose(got[:, :, 1], direct[:, :, 1], atol=1e-4)
        assert (confidence > 0.9).all()
    off = HRNetPipeline(None, network, config, flip_permutation=None)._crop_keypoints(batch)[0]
    np.testing.assert_allclose(off, direct)
