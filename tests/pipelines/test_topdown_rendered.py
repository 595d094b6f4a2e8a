"""The top-down models and pipelines on the renderer's own output (`patriot render`, a few small
frames): training reads its COCO labels, and `patriot track` runs through with tiny weights."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from patriot.cli import main
from patriot.data.coco_dataset import KeypointCropDataset, load_coco
from patriot.data.codecs import HeatmapCodec
from patriot.data.crops import apply_affine, invert_affine
from patriot.models.checkpoint import load_checkpoint
from tests.egl import skip_without_egl
from tests.models.tiny import write_tiny_weights

torch.set_num_threads(1)  # see tests/models/conftest.py


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    out = tmp_path_factory.mktemp("render") / "clip"
    argv = ["render", "two-aircraft-occlusion", "--out", str(out), "--scale", "0.25", "--max-frames", "2"]
    skip_without_egl()
    assert main([*argv, "--cameras", "pano_2", "pano_3", "fixed_fwd", "--quiet"]) == 0
    return out


def test_keypoint_targets_map_back_to_the_rendered_labels(rendered):
    data = load_coco(rendered)
    codec = HeatmapCodec((128, 128), 4, 2.0)
    dataset = KeypointCropDataset(data, codec)
    assert len(dataset) > 0
    for index in range(len(dataset)):
        sample = dataset[(0, index)]
        xy, _ = codec.decode(sample["heatmaps"].numpy())
        image_xy = apply_affine(invert_affine(sample["affine"].numpy()), xy)
        truth = sample["keypoints"].numpy()
        crop_xy = apply_affine(sample["affine"].numpy(), truth[:, :2])
        inside = (truth[:, 2] > 0) & (crop_xy >= 0).all(axis=1) & (crop_xy <= 127).all(axis=1)
        np.testing.assert_allclose(image_xy[inside], truth[inside, :2], atol=0.05)


def test_one_training_step_on_rendered_data(rendered, tmp_path):
    out = tmp_path / "hrnet.pt"
    argv = [
        "train",
        "hrnet",
        "--data",
        str(rendered),
        "--out",
        str(out),
        "--max-steps",
        "1",
        "--batch-size",
        "2",
    ]
    assert main([*argv, "--no-progress", "--val-limit", "4", "--input-size", "64"]) == 0
    checkpoint = load_checkpoint(out, "hrnet")
    assert checkpoint.training["step"] == 1 and checkpoint.metrics["step"] == 1
    assert checkpoint.data["train"]["images"] == 6 and checkpoint.metrics["oks_AP"] >= 0


@pytest.mark.parametrize("pipeline,stage", [("hrnet", "keypoints"), ("encdec", "yaw")])
def test_track_a_rendered_clip(rendered, tmp_path_factory, tmp_path, monkeypatch, pipeline, stage):
    weights = write_tiny_weights(tmp_path_factory.mktemp("weights"))
    out = tmp_path / "poses.jsonl"
    argv = ["track", str(rendered), "--pipeline", pipeline, "--out", str(out)]
    if pipeline == "hrnet":  # checkpoints given on the command line
        argv += [
            "--checkpoint",
            str(weights / "hrnet.pt"),
            "--detector-checkpoint",
            str(weights / "detector.pt"),
        ]
    else:  # checkpoints found where the shipped weights live
        monkeypatch.setenv("PATRIOT_WEIGHTS", str(weights))
    assert main(argv) == 0
    assert len(out.read_text().splitlines()) == 2
    frames = json.loads(out.with_suffix(".timings.json").read_text())["frames"]
    assert frames[0]["detector"] > 0 and stage in frames[0]
