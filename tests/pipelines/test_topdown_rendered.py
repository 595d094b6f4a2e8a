"""The top-down models and pipelines on the renderer's own output (`patriot render`, a few small
frames): training reads its COCO labels, and `patriot track` runs through with tiny weights."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest
import torch
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from patriot.assets import load_aircraft
from patriot.cli import main
from patriot.data.coco_dataset import KeypointCropDataset, load_coco
from patriot.data.codecs import HeatmapCodec
from patriot.data.crops import apply_affine, invert_affine
from patriot.models.checkpoint import load_checkpoint, load_model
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
    assert checkpoint.data["train"]["images"] == 6 and checkpoint.metrics["val_on"] == "train"
    model, _ = load_model(out, "hrnet")
    reference = cocoeval_of_the_saved_model(rendered, model, checkpoint.model_config(), limit=4)
    # the trainer validated these weights in the same layout, on the same batch: the same kernels,
    # so the values differ only by the checkpoint's rounding to 4 decimals
    for name, value in reference.items():
        assert checkpoint.metrics[name] == pytest.approx(value, abs=5e-5 + 1e-9), name


def cocoeval_of_the_saved_model(root, model, config, limit: int) -> dict[str, float]:
    """pycocotools' COCOeval, on the dataset's own annotations.json, of ``model``'s keypoints on
    the ``limit`` crops spread evenly through the annotations (the trainer's validation subset),
    read out of the heatmaps with the codec's DARK decoding as the trainer does; and the median
    and mean pixel distance to the file's visible keypoints."""
    data = load_coco(root)
    codec = HeatmapCodec(config.input_size, config.stride, config.sigma)
    dataset = KeypointCropDataset(data, codec)
    indices = np.linspace(0, len(dataset) - 1, limit).round().astype(int)
    samples = [dataset[(0, int(i))] for i in indices]
    with torch.no_grad():
        heatmaps = model(torch.stack([sample["image"] for sample in samples])).numpy()
    crop_xy, confidence = codec.decode(heatmaps, "dark")
    results, errors = [], []
    for sample, index, xy, score in zip(samples, indices, crop_xy, confidence, strict=True):
        image_xy = apply_affine(invert_affine(sample["affine"].numpy()), xy)
        annotation = dataset.annotations[index]
        truth = np.reshape(annotation["keypoints"], (-1, 3))
        visible = truth[:, 2] == 2
        errors += np.hypot(*(image_xy[visible] - truth[visible, :2]).T).tolist()
        results.append(
            {
                "image_id": int(annotation["image_id"]),
                "category_id": int(annotation["category_id"]),
                "keypoints": np.column_stack([image_xy, score]).reshape(-1).tolist(),
                "score": float(score.mean()),
            }
        )
    with contextlib.redirect_stdout(io.StringIO()):
        truth = COCO(str(root / "annotations.json"))
        evaluator = COCOeval(truth, truth.loadRes(results), "keypoints")
        evaluator.params.imgIds = sorted({result["image_id"] for result in results})
        evaluator.params.kpt_oks_sigmas = load_aircraft("fa18").sigmas
        evaluator.evaluate()
        evaluator.accumulate()
        evaluator.summarize()
    stats = np.maximum(evaluator.stats, 0.0)  # −1: no object of that size
    pixels = {"px_median": float(np.median(errors)), "px_mean": float(np.mean(errors))}
    return {"oks_AP": stats[0], "oks_AP50": stats[1], "oks_AP75": stats[2], **pixels}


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
