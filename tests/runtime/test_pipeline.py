"""``runtime="onnx"`` on the hrnet pipeline: the same detections and keypoints as torch on a toy
clip (tiny untrained weights, tests/models/tiny.py) and the same poses with the shipped weights on
a small render; the export made once into the cache and reused; a cached model that does not match
its checkpoint refused in one line."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from patriot.cli import build_parser
from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import load_images
from patriot.runtime.networks import OnnxDetector, OnnxNetwork, cache_dir
from patriot.synth.dataset import RenderOptions, render_scenario
from patriot.synth.scenario import load_scenario
from tests.models.tiny import toy_dataset, write_tiny_weights

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    return toy_dataset(tmp_path_factory.mktemp("clip") / "ds", frames=2)


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    return write_tiny_weights(tmp_path_factory.mktemp("weights"))


def _pipeline(weights, runtime):
    return build_pipeline(
        "hrnet",
        runtime=runtime,
        checkpoint=weights / "hrnet.pt",
        detector_checkpoint=weights / "detector.pt",
        device="cpu",
        outline=False,
    )


def test_onnx_gives_the_same_detections_and_keypoints_as_torch(clip, weights, tmp_path, monkeypatch):
    monkeypatch.setenv("PATRIOT_ONNX_CACHE", str(tmp_path))  # its own cache: other tests export too
    dataset = RenderedDataset(clip)
    torch_pipeline, onnx_pipeline = _pipeline(weights, "torch"), _pipeline(weights, "onnx")
    assert isinstance(onnx_pipeline.model, OnnxNetwork) and isinstance(
        onnx_pipeline.detector.model, OnnxDetector
    )
    poses = 0  # (an untrained network's poses are not compared: its scattered keypoints make
    # the solve so ill-conditioned that float noise can pick another local minimum)
    for frame_set in dataset.frames():
        images = load_images(frame_set.image_paths)
        ours = onnx_pipeline.process(frame_set, dataset.camera_by_name, images)
        theirs = torch_pipeline.process(frame_set, dataset.camera_by_name, images)
        assert [k.asset_id for k in ours.keypoints] == [k.asset_id for k in theirs.keypoints]
        for a, b in zip(ours.keypoints, theirs.keypoints, strict=True):
            np.testing.assert_allclose(a.box, b.box, atol=0.5)
            found = (a.confidence > 0) & (b.confidence > 0)
            assert np.array_equal(a.confidence > 0, b.confidence > 0)
            # in crop pixels (the export check's unit): a crop pixel spans this many image pixels
            crop_pixel = 1.25 * float(np.max(b.box[2:] - b.box[:2])) / torch_pipeline.config.input_size[0]
            gaps = np.linalg.norm(a.xy[found] - b.xy[found], axis=1) / crop_pixel
            # The untrained heatmaps are nearly flat (≈ 1 everywhere), where DARK's sub-pixel step, a
            # log-ratio of almost equal neighbours, magnifies float noise: most keypoints stay within
            # the trained networks' 0.05 px (checked on the shipped ones by `patriot export`), a few
            # drift further.
            assert np.median(gaps) <= 0.05 and gaps.max() <= 0.5
        assert len(ours.poses) == len(theirs.poses)
        poses += len(ours.poses)
    assert poses > 0, "the biased tiny detector must give the solver something"
    exports = sorted(p.name.split("-")[0] for p in cache_dir().glob("*.onnx"))
    assert exports == ["detector", "hrnet"]  # the people detector stays on PEOPLE_RUNTIME (torch)


@pytest.fixture(scope="module")
def render(tmp_path_factory):
    """One time step of the built-in scenario at 960×540 through the camera that sees most of
    both aircraft. (Through pano_2, one aircraft's keypoint has two near-equal candidates, flipped and
    unflipped crop 6 px apart, and float noise decides which wins; such a choice moves a pose by
    centimetres on either runtime alike, so it is no test of the runtime.)"""
    out = tmp_path_factory.mktemp("render") / "ds"
    options = RenderOptions(scale=0.5, cameras=["fixed_fwd"], max_frames=1, progress=False)
    render_scenario(load_scenario("two-aircraft-occlusion"), out, options)
    return RenderedDataset(out)


def test_onnx_gives_the_same_poses_as_torch_with_the_shipped_weights(render):
    frame_set = render.frames()[0]
    images = load_images(frame_set.image_paths)
    estimates = {
        runtime: build_pipeline("hrnet", runtime=runtime, device="cpu", outline=False).process(
            frame_set, render.camera_by_name, images
        )
        for runtime in ("onnx", "torch")
    }
    ours, theirs = estimates["onnx"].poses, estimates["torch"].poses
    assert len(ours) == len(theirs) >= 1
    for a, b in zip(ours, theirs, strict=True):
        assert a.class_name == b.class_name
        assert math.hypot(a.x - b.x, a.y - b.y) < 0.003  # 3 mm
        if a.yaw_deg is None or b.yaw_deg is None:  # a person: placed by position only
            assert a.yaw_deg is b.yaw_deg is None and a.class_name == "person"
            continue
        assert abs((a.yaw_deg - b.yaw_deg + 180) % 360 - 180) < 0.01


def test_an_image_with_no_region_proposal_gives_no_detections_on_either_runtime(render):
    # a uniform grey image: the shipped detector's RPN keeps no proposal (torch returns no box),
    # which the exported box head's reshape cannot take. A deck frame goes first: the export is
    # traced on its first call's inputs, as in a pipeline's first time step.
    from patriot.pipelines.topdown import DetectorStage

    frame = load_images(render.frames()[0].image_paths)
    blank = {"blank": np.full((288, 512, 3), 128, np.uint8)}
    for runtime in ("torch", "onnx"):
        stage = DetectorStage.load(None, torch.device("cpu"), runtime, share=False)
        assert len(next(iter(stage._detect_images(frame, 0.0).values()))) > 0, runtime
        assert len(stage._detect_images(blank, 0.0)["blank"]) == 0, runtime


def test_a_cached_model_of_another_checkpoint_is_refused(clip, weights, tmp_path, monkeypatch):
    monkeypatch.setenv("PATRIOT_ONNX_CACHE", str(tmp_path))
    images = load_images(RenderedDataset(clip).frames()[0].image_paths)
    pipeline = _pipeline(weights, "onnx")
    pipeline.keypoints(images)
    hrnet = next(tmp_path.glob("hrnet-*.onnx"))
    # another checkpoint's export (encdec) under the hrnet checkpoint's cache name
    encdec = build_pipeline(
        "encdec",
        runtime="onnx",
        checkpoint=weights / "encdec.pt",
        detector_checkpoint=weights / "detector.pt",
        device="cpu",
        outline=False,
    )
    side = encdec.config.input_size
    encdec.model(torch.rand(2, 3, side, side))
    hrnet.write_bytes(next(tmp_path.glob("encdec-*.onnx")).read_bytes())
    with pytest.raises(PatriotError, match="model_name is 'encdec', the pipeline needs 'hrnet'") as error:
        _pipeline(weights, "onnx").keypoints(images)
    assert "\n" not in str(error.value)


def test_runtime_is_a_choice_on_track_and_eval(capsys):
    parser = build_parser()
    for verb in (["track", "DIR", "--out", "p.jsonl"], ["eval", "DIR", "--pipelines", "hrnet", "--out", "R"]):
        assert parser.parse_args([*verb, "--runtime", "onnx"]).runtime == "onnx"
        with pytest.raises(SystemExit):
            parser.parse_args([*verb, "--runtime", "tensorflow"])
    with pytest.raises(PatriotError, match="unknown runtime 'tensorflow'"):
        build_pipeline("hrnet", runtime="tensorflow")
