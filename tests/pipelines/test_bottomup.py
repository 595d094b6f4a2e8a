"""The bottom-up pipelines on a toy clip with tiny untrained weights: the plumbing (whole frames →
network → decoded instances → image keypoints → solver → fusion), not the accuracy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from patriot.models.instance_selection import SelectionOptions
from patriot.pipelines.base import FrameEstimate
from patriot.pipelines.registry import BUILDERS, REQUIRED_WEIGHTS, build_pipeline
from patriot.pipelines.runner import load_images
from tests.models.bottomup_tiny import TINY_PIFPAF_HRNET, write_tiny_bottomup_weights
from tests.models.tiny import toy_dataset

torch.set_num_threads(1)

# every decoded instance: the untrained network's are fragments that the default selection drops
KEEP_ALL = SelectionOptions(min_keypoints=1, min_score=0.0, nms_iou=1.01, max_instances=10**6)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    return toy_dataset(tmp_path_factory.mktemp("clip") / "ds", frames=1)


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    return write_tiny_bottomup_weights(tmp_path_factory.mktemp("weights"))


@pytest.fixture(scope="module")
def hrnet_pifpaf_weights(tmp_path_factory):
    return write_tiny_bottomup_weights(tmp_path_factory.mktemp("weights_hrnet"), TINY_PIFPAF_HRNET)


@pytest.mark.parametrize("name", ["pifpaf", "higherhrnet", "pifpaf-on-hrnet"])
def test_one_time_step_through_the_pipeline(clip, weights, hrnet_pifpaf_weights, name):
    dataset = RenderedDataset(clip)
    if name == "pifpaf-on-hrnet":
        name, weights = "pifpaf", hrnet_pifpaf_weights
    selection = {"selection": KEEP_ALL} if name == "pifpaf" else {}
    pipeline = build_pipeline(name, checkpoint=weights / f"{name}.pt", device="cpu", **selection)
    frame_set = dataset.frames()[0]
    images = load_images(frame_set.image_paths)
    estimate = pipeline.process(frame_set, dataset.camera_by_name, images)
    assert isinstance(estimate, FrameEstimate) and estimate.frame == frame_set.frame
    assert {"network", "decoding", "solver+fusion"} <= set(estimate.stage_seconds)
    assert estimate.keypoints, "the biased untrained network must hand keypoint sets to the solver"
    for keypoints in estimate.keypoints:
        height, width = images[keypoints.camera].shape[:2]
        found = keypoints.confidence > 0
        assert keypoints.xy.shape == (17, 2) and found.sum() >= pipeline.min_keypoints
        assert (keypoints.xy[found] >= -0.5).all() and (
            keypoints.xy[found] <= [width - 0.5, height - 0.5]
        ).all()
    for pose in estimate.poses:
        assert np.isfinite([pose.x, pose.y]).all()
    assert all("camera" in pose.extra for pose in estimate.camera_poses)


@pytest.mark.parametrize("name", ["pifpaf", "higherhrnet"])
def test_missing_weights_name_the_training_command(tmp_path, name):
    assert name in BUILDERS and REQUIRED_WEIGHTS[name] == (name,)
    with pytest.raises(PatriotError, match=f"patriot train {name} "):
        build_pipeline(name, checkpoint=tmp_path / "absent.pt")
