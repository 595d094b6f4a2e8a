"""The hrnet pipeline on a toy clip with tiny untrained weights: the plumbing (detector → crops →
heatmaps → image keypoints → solver → fusion), not the accuracy. `patriot track` on a rendered
clip: tests/pipelines/test_topdown_rendered.py."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from patriot.cli import main
from patriot.data.crops import apply_affine, box_to_centre_size, crop_affine, invert_affine
from patriot.data.rendered import RenderedDataset
from patriot.pipelines import topdown
from patriot.pipelines.registry import build_pipeline, shipped_pipelines
from patriot.pipelines.runner import load_images
from patriot.records import Detections
from tests.models.tiny import toy_dataset, write_tiny_weights

torch.set_num_threads(1)  # see tests/models/conftest.py


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    return toy_dataset(tmp_path_factory.mktemp("clip") / "ds", frames=3)


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    return write_tiny_weights(tmp_path_factory.mktemp("weights"))


def test_keypoints_come_back_in_image_pixels_inside_their_crops(clip, weights):
    dataset = RenderedDataset(clip)
    pipeline = build_pipeline(
        "hrnet", checkpoint=weights / "hrnet.pt", detector_checkpoint=weights / "detector.pt", device="cpu"
    )
    frame_set = dataset.frames()[0]
    images = load_images(frame_set.image_paths)
    estimate = pipeline.process(frame_set, dataset.camera_by_name, images)
    assert estimate.keypoints, "the biased detector must hand crops to the keypoint network"
    side = pipeline.config.input_size[0]
    for keypoints in estimate.keypoints:
        assert keypoints.xy.shape == (17, 2) and keypoints.class_name == "fa18"
        # the crop's corners mapped back to the image bound the keypoints
        crop_centre, crop_size = box_to_centre_size(keypoints.box, 1.0, pipeline.padding)
        affine = crop_affine(crop_centre, crop_size, (side, side))
        corners = apply_affine(invert_affine(affine), np.array([[-0.5, -0.5], [side - 0.5, side - 0.5]]))
        valid = keypoints.confidence > 0
        assert (keypoints.xy[valid] >= corners[0] - 1e-6).all() and (
            keypoints.xy[valid] <= corners[1] + 1e-6
        ).all()
    assert {"detector", "keypoints", "solver+fusion"} <= set(estimate.stage_seconds)
    assert estimate.camera_poses and all(pose.camera is not None for pose in estimate.camera_poses)


def test_batched_detection_over_cameras_matches_one_camera_at_a_time(clip, weights):
    dataset = RenderedDataset(clip)
    images = load_images(dataset.frames()[1].image_paths)
    stage = topdown.DetectorStage.load(weights / "detector.pt", torch.device("cpu"), score_threshold=0.3)
    batched = stage(images)
    stage.batch_cameras = False
    single = stage(images)
    for camera in images:
        assert len(batched[camera]) == len(single[camera]) > 0
        # batch 2 and batch 1 may take different float32 conv and matmul kernels, which differ in
        # summation order only: the longest sum (the box head's fc6, K = 7·7·256 = 12544 terms) is
        # within K·eps ≈ 1.5e-3 of its magnitude, 0.72 px of a box coordinate ≤ 480 px; a
        # camera's image, scale or boxes mixed up with another's moves them by tens of pixels
        np.testing.assert_allclose(batched[camera].boxes, single[camera].boxes, atol=1.0)


def test_missing_weights_name_the_training_command(clip, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("PATRIOT_WEIGHTS", str(tmp_path / "empty"))
    assert main(["track", str(clip), "--pipeline", "hrnet", "--out", str(tmp_path / "p.jsonl")]) == 2
    error = capsys.readouterr().err.strip()
    assert "\n" not in error and "no detector weights" in error and "patriot train detector" in error


def test_a_second_pipeline_reuses_the_detections_and_reports_their_cost(clip, weights):
    images = load_images(RenderedDataset(clip).frames()[2].image_paths)
    first = topdown.DetectorStage.load(weights / "detector.pt", torch.device("cpu"), score_threshold=0.31)
    found = first(images)
    again = topdown.DetectorStage.load(weights / "detector.pt", torch.device("cpu"), score_threshold=0.31)
    calls = []
    again._detect = lambda imgs: calls.append(1) or {}
    reused = again(images)
    assert calls == [] and again.last_seconds == first.last_seconds > 0
    assert all(np.array_equal(reused[c].boxes, found[c].boxes) for c in images)
    changed = {name: image.copy() for name, image in images.items()}
    next(iter(changed.values()))[0, 0] ^= 1  # one pixel of one camera
    again(changed)
    assert calls == [1]
    again.share = False
    again(images)
    assert calls == [1, 1]


def test_patriot_weights_chooses_the_directory_the_pipelines_load_from(weights, tmp_path, monkeypatch):
    monkeypatch.setenv("PATRIOT_WEIGHTS", str(weights))
    assert shipped_pipelines()[:3] == ["oracle", "hrnet", "encdec"]
    assert topdown.weights_path("hrnet") == weights / "hrnet.pt"
    monkeypatch.setenv("PATRIOT_WEIGHTS", str(tmp_path / "none"))
    assert shipped_pipelines() == ["oracle"]


def test_one_aircraft_boxed_as_two_classes_keeps_the_better_box():
    boxes = [
        [100, 100, 300, 200],  # fa18
        [110, 105, 305, 210],  # the same aircraft as an e2 (IoU ≈ 0.82), less sure
        [400, 100, 600, 200],  # another aircraft
        [100, 100, 300, 200],  # a person in the same box: not an aircraft, dropped
        [250, 120, 450, 220],  # an aircraft behind the first (IoU ≈ 0.14): kept
    ]
    found = Detections("pano_1", boxes, [0.9, 0.6, 0.8, 0.95, 0.5], ["fa18", "e2", "mh60", "person", "fa18"])
    kept = topdown.aircraft_detections(found, max_detections=10)
    assert kept.class_names == ["fa18", "mh60", "fa18"]
    np.testing.assert_allclose(kept.confidence, [0.9, 0.8, 0.5])
    np.testing.assert_allclose(kept.boxes[1], boxes[2])
    assert topdown.aircraft_detections(found, max_detections=1).class_names == ["fa18"]
    assert len(topdown.aircraft_detections(found[np.array([3])], max_detections=10)) == 0


def tracked_aircraft(frame_set, sigma_m: float) -> list:
    """The frame's true aircraft as a tracker's predictions known to ``sigma_m`` metres."""
    covariance = np.diag([sigma_m**2, sigma_m**2, np.radians(1.0) ** 2])
    return [
        dataclasses.replace(pose, covariance=covariance)
        for pose in frame_set.truth.assets
        if pose.class_name == "fa18"
    ]


def rotating_pipeline(weights, **options):
    """The tiny-weights hrnet pipeline with the detector on one camera a step, no outline stage."""
    return build_pipeline(
        "hrnet",
        checkpoint=weights / "hrnet.pt",
        detector_checkpoint=weights / "detector.pt",
        device="cpu",
        detector_cameras=1,
        outline=False,
        **options,
    )


def test_with_a_detector_rotation_the_other_cameras_are_cropped_at_the_tracks(clip, weights):
    """``detector_cameras=1``: with an aircraft tracked to within a metre, the detector sees one
    camera a step, in turn, and the other camera's keypoints come from the crop at the track's
    prediction; a prediction known only to metres has the cameras that may see it searched too."""
    dataset = RenderedDataset(clip)
    pipeline = rotating_pipeline(weights)
    searched: list[list[str]] = []
    stage = pipeline.detector
    stage.share = False
    detect = stage._detect
    stage._detect = lambda images: searched.append(sorted(images)) or detect(images)
    cropped: list[set[tuple[str, float]]] = []  # per keypoint pass: (camera, detector score) of its crops
    estimate = pipeline._estimate
    pipeline._estimate = lambda crops: cropped.append({(c.camera, c.score) for c in crops}) or estimate(crops)
    frame_set = dataset.frames()[0]
    images = load_images(frame_set.image_paths)
    aircraft = tracked_aircraft(frame_set, sigma_m=0.1)
    pipeline.keypoints(images, dataset.camera_by_name, hints=[])  # nothing tracked: every camera
    assert searched[-1] == sorted(images)
    # a prediction known only to metres (a new track's, a coasting one's): the cameras that may see
    # it are searched too (both cameras see this aircraft)
    pipeline.keypoints(images, dataset.camera_by_name, hints=tracked_aircraft(frame_set, sigma_m=3.0))
    assert searched[-1] == sorted(images)
    # ... and only those: one coasting 2 km out at sea, in no camera's view, leaves the turn as it is
    at_sea = [dataclasses.replace(pose, x=pose.x + 2000.0) for pose in tracked_aircraft(frame_set, 3.0)]
    pipeline.keypoints(images, dataset.camera_by_name, hints=at_sea)
    assert len(searched[-1]) == 1
    for _ in range(2):
        cropped.clear()
        pipeline.keypoints(images, dataset.camera_by_name, hints=aircraft)
        (camera,) = searched[-1]
        (other,) = [name for name in images if name != camera]
        # the camera left out is cropped where the track projects (a hint crop: detector score 0)
        assert (other, 0.0) in cropped[0]
    assert searched[-2] != searched[-1]  # the turn moved on to the other camera


@pytest.mark.parametrize("refine_track_crops", [True, False])
def test_the_crops_at_the_tracks_skip_the_refine_pass_when_asked(clip, weights, refine_track_crops):
    dataset = RenderedDataset(clip)
    pipeline = rotating_pipeline(weights, refine_track_crops=refine_track_crops)
    passes: list[list[float]] = []  # per keypoint pass: the detector scores of its crops (0: a track's)
    estimate = pipeline._estimate
    pipeline._estimate = lambda crops: passes.append([c.score for c in crops]) or estimate(crops)
    frame_set = dataset.frames()[0]
    aircraft = tracked_aircraft(frame_set, sigma_m=0.1)
    pipeline.keypoints(load_images(frame_set.image_paths), dataset.camera_by_name, hints=aircraft)
    first, refined = passes
    assert 0.0 in first  # the camera the detector left out this turn is cropped at the track
    assert (0.0 in refined) is refine_track_crops


def test_aircraft_with_too_few_keypoints_reach_the_tracker_unsolved(clip, weights):
    dataset = RenderedDataset(clip)
    pipeline = build_pipeline(  # the aircraft alone: the people detector's crew poses left out
        "hrnet",
        checkpoint=weights / "hrnet.pt",
        detector_checkpoint=weights / "detector.pt",
        device="cpu",
        people_detector=False,
    )
    frame_set = dataset.frames()[0]
    images = load_images(frame_set.image_paths)
    solved = pipeline.process(frame_set, dataset.camera_by_name, images)
    assert solved.keypoints and all((k.confidence > 0).any() for k in solved.keypoints)
    pipeline.min_keypoints = 18  # more than an aircraft has: every set is too few to solve
    estimate = pipeline.process(frame_set, dataset.camera_by_name, images)
    assert estimate.keypoints == [] and estimate.camera_poses == []
    # the same detections, their found keypoints as they are
    assert len(estimate.unsolved) == len(solved.keypoints)
    for measurement, keypoints in zip(estimate.unsolved, solved.keypoints, strict=True):
        assert measurement.camera.name == keypoints.camera and measurement.class_name == "fa18"
        assert measurement.keypoint_index.tolist() == np.flatnonzero(keypoints.confidence > 0).tolist()
        assert "@" not in measurement.asset_id  # detector crops, not those at a track's prediction


def test_the_flip_test_inputs_are_the_crops_then_their_mirror_images_exactly():
    """The batch and its mirror images, the same floats as torch's flip, for a contiguous batch and
    for views into a larger one (a chunk of the crops; a window), laid out contiguous."""
    from patriot.pipelines.hrnet import with_mirror_images

    batch = torch.rand(5, 3, 12, 10, generator=torch.Generator().manual_seed(0))
    for crops in (batch, batch[1:4], batch[:, :, 2:9]):
        both = with_mirror_images(crops)
        assert torch.equal(both, torch.cat([crops, crops.flip(-1)]))
        assert both.is_contiguous()


def test_one_network_pass_over_crops_and_mirrors_matches_two_passes(weights):
    """The flip test in one pass of 2n crops gives the keypoints of a pass over the crops and one
    over their mirror images, merged as before (an independent reference built here from the
    network, the codec and the flip-test merge). Per crop, a convolution's sums do not depend on
    the batch beside it, but the CPU kernels may split the work differently for 2n crops: float32
    heatmaps then differ in the last bits (~1e-7 of their range), which moves a DARK-decoded
    keypoint by far less than 1e-3 px."""
    from patriot.pipelines.flip_test import merge_estimates, unflip_keypoints

    pipeline = build_pipeline(
        "hrnet", checkpoint=weights / "hrnet.pt", detector_checkpoint=weights / "detector.pt", device="cpu"
    )
    assert pipeline.flip_permutation is not None
    width, height = pipeline.config.input_size
    batch = torch.rand(3, 3, height, width, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        xy, confidence = pipeline._crop_keypoints(batch)
        codec = pipeline.codec
        plain = codec.decode(pipeline.model(batch).numpy(), pipeline.refine)
        mirrored = codec.decode(pipeline.model(batch.flip(-1)).numpy(), pipeline.refine)
    flip_xy, flip_confidence = unflip_keypoints(*mirrored, width, pipeline.flip_permutation)
    want_xy, want_confidence = merge_estimates(*plain, flip_xy, flip_confidence, pipeline.flip_agreement_px)
    assert xy.shape == want_xy.shape == (3, pipeline.config.num_keypoints, 2)
    np.testing.assert_allclose(xy, want_xy, atol=1e-3)
    np.testing.assert_allclose(confidence, want_confidence, atol=1e-5)
