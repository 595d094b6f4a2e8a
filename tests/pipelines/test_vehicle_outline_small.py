"""A vehicle too small in the images for the outline fit to tell its front: the toy dataset's tow
tractor (``patriot.data.toy``: a cuboid drawn with OpenCV, about 7 px a metre in its finest
camera at 480×270, in the size band where a fit is taken only when it names its front clearly),
through the oracle pipeline with its outline fit, against the dataset's truth."""

from __future__ import annotations

import math

from patriot.data.rendered import RenderedDataset
from patriot.data.toy import write_toy_dataset
from patriot.pipelines.oracle import OraclePipeline
from patriot.pipelines.vehicle_outline import VehicleOutlineConfig, pixels_per_metre


def test_a_small_vehicle_the_mesh_outline_does_not_match_gets_no_confident_wrong_heading(tmp_path):
    dataset = RenderedDataset(write_toy_dataset(tmp_path / "toy", frames=6))
    cameras = dataset.camera_by_name
    pipeline = OraclePipeline()
    config = VehicleOutlineConfig()
    checked = 0
    for frame_set in dataset.frames():
        truth = next(a for a in frame_set.truth.assets if a.class_name == "tractor")
        poses = [p for p in pipeline.process(frame_set, cameras).poses if p.class_name == "tractor"]
        assert len(poses) == 1
        pose = poses[0]
        resolution = pixels_per_metre(pose, [cameras[n] for n in pose.cameras])
        assert config.small_min_px_per_m <= resolution < config.min_px_per_m
        # the drawn cuboid has no front to tell: a heading named is a guess, so none is named
        # (an axis or nothing), and the position stays where the boxes put it, within a metre
        assert pose.yaw_deg is None or pose.yaw_axis, (frame_set.frame, pose.yaw_deg, truth.yaw_deg)
        assert pose.front_evidence is None
        assert math.hypot(pose.x - truth.x, pose.y - truth.y) < 1.0
        checked += 1
    assert checked == 6
