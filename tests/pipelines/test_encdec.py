"""The encdec pipeline: the box → deck geometry, the yaw chain (network target ↔ deck yaw), and the
pipeline on a toy clip with tiny untrained weights (`patriot track`: test_topdown_rendered.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from patriot.data.coco_dataset import YawCropDataset, crop_points_from_normalised, load_coco
from patriot.data.codecs import YawBinCodec
from patriot.geometry.camera import project_points
from patriot.pipelines.encdec import EncDecPipeline, box_position
from patriot.pipelines.topdown import Crop
from patriot.records import wrap_deg
from tests.models.tiny import TINY_ENCDEC, toy_dataset, write_tiny_weights

torch.set_num_threads(1)  # see tests/models/conftest.py


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    return toy_dataset(tmp_path_factory.mktemp("clip") / "ds", frames=3)


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    return write_tiny_weights(tmp_path_factory.mktemp("weights"))


@pytest.mark.parametrize("mode,height", [("center", 0.0), ("bottom", 0.0), ("center-plane", 1.9)])
def test_box_position_inverts_the_projection(rig, mode, height):
    camera = rig[3]
    point = np.array([[120.0, -4.0, height]])
    pixel, _ = project_points(camera, point)
    u, v = pixel[0]
    box = (
        np.array([u - 30, v - 40, u + 30, v + 40])
        if mode != "bottom"
        else np.array([u - 30, v - 80, u + 30, v])
    )
    xy, covariance = box_position(camera, box, mode, plane_height=height)
    np.testing.assert_allclose(xy, point[0, :2], atol=1e-6)
    # the uncertainty is largest along the viewing direction (depth), not across it
    values, vectors = np.linalg.eigh(covariance)
    along = point[0, :2] - camera.center[:2]
    assert abs(vectors[:, 1] @ along) / np.linalg.norm(along) > 0.9 and values[1] > 4 * values[0]


def test_training_targets_are_inverted_by_the_pipeline(clip):
    """A network that outputs exactly its training targets gives back the true deck pose: the yaw
    through the crop-centre ray, the position through the reference point's ray."""
    data = load_coco(clip)
    codec = YawBinCodec(TINY_ENCDEC.num_bins, TINY_ENCDEC.overlap)
    dataset = YawCropDataset(data, codec, input_size=TINY_ENCDEC.input_size)
    pipeline = EncDecPipeline(None, torch.nn.Identity(), TINY_ENCDEC)
    assert pipeline.position == "reference"
    for index in range(len(dataset)):
        ann, sample = dataset.annotations[index], dataset[(0, index)]
        camera = data.cameras[data.images[ann["image_id"]]["camera"]]
        x, y, w, h = ann["bbox"]
        box, affine = np.array([x, y, x + w, y + h]), sample["affine"].numpy()
        crop = Crop(camera.name, 0, "fa18", 0.9, box, affine, np.zeros((1, 1, 3)))
        reference = crop_points_from_normalised(sample["reference"].numpy(), TINY_ENCDEC.input_size)
        pose = pipeline._pose(crop, camera, sample["yaw_rel"], 0.8, reference)
        assert abs(wrap_deg(pose.yaw_deg - ann["pose"]["yaw_deg"])) < 1e-6
        assert math.hypot(pose.x - ann["pose"]["x"], pose.y - ann["pose"]["y"]) < 1e-3
        assert pose.camera == camera.name and pose.confidence == pytest.approx(0.72)
        assert pose.covariance[2, 2] == pytest.approx(math.radians(3.0 / 0.8) ** 2)


def test_encdec_camera_poses_are_fused_per_asset(clip, weights):
    from patriot.data.rendered import RenderedDataset
    from patriot.pipelines.registry import build_pipeline
    from patriot.pipelines.runner import load_images

    dataset = RenderedDataset(clip)
    pipeline = build_pipeline(  # the aircraft alone: the people detector's crew poses left out
        "encdec",
        checkpoint=weights / "encdec.pt",
        detector_checkpoint=weights / "detector.pt",
        device="cpu",
        people_detector=False,
    )
    frame_set = dataset.frames()[0]
    estimate = pipeline.process(frame_set, dataset.camera_by_name, load_images(frame_set.image_paths))
    assert estimate.camera_poses, "the biased detector must hand crops to the network"
    assert 0 < len(estimate.poses) <= len(estimate.camera_poses)
    for pose in estimate.camera_poses:
        assert pose.covariance.shape == (3, 3) and np.isfinite(pose.covariance).all()
        assert -180 < pose.yaw_deg <= 180 and 0 <= pose.confidence <= 1
    assert sum(len(p.cameras) for p in estimate.poses) == len(estimate.camera_poses)


def _camera_pose(camera: str, x: float, y: float, box: list[float], confidence: float = 0.5):
    from patriot.records import DeckPose

    return DeckPose(f"{camera}#{x}", "fa18", x, y, 0.0, confidence, np.eye(3), camera=camera, box=tuple(box))


def test_one_cameras_part_boxes_on_an_aircraft_are_cut_to_the_whole_one():
    """Two boxes on one aircraft in one camera (the whole aircraft, a wing of it) give poses metres
    apart; the larger box stays, even when the part scored higher. A second aircraft a folded
    wingspan away and the same aircraft in another camera stay."""
    pipeline = EncDecPipeline(None, torch.nn.Identity(), TINY_ENCDEC)
    whole = _camera_pose("fixed_fwd", 100.0, 0.0, [100, 100, 400, 250], confidence=0.3)
    part = _camera_pose("fixed_fwd", 103.0, -2.0, [250, 150, 400, 250], confidence=0.6)
    neighbour = _camera_pose("fixed_fwd", 100.0, 9.0, [380, 90, 600, 240])
    other_camera = _camera_pose("pano_2", 103.0, -2.0, [10, 10, 40, 30])
    kept = pipeline.without_duplicates([part, whole, neighbour, other_camera])
    assert kept == [whole, neighbour, other_camera]
    pipeline.duplicate_fraction = 0.0  # off: every pose stays
    assert len(pipeline.without_duplicates([part, whole, neighbour, other_camera])) == 4


def test_position_and_yaw_sigmas_come_from_the_checkpoint(clip):
    """The covariances use the checkpoint's validation σs: 2× the σ, 4× the position covariance."""
    import dataclasses

    data = load_coco(clip)
    codec = YawBinCodec(TINY_ENCDEC.num_bins, TINY_ENCDEC.overlap)
    sample = YawCropDataset(data, codec, input_size=TINY_ENCDEC.input_size)[(0, 0)]
    ann = YawCropDataset(data, codec, input_size=TINY_ENCDEC.input_size).annotations[0]
    camera = data.cameras[data.images[ann["image_id"]]["camera"]]
    x, y, w, h = ann["bbox"]
    crop = Crop(
        camera.name,
        0,
        "fa18",
        0.9,
        np.array([x, y, x + w, y + h]),
        sample["affine"].numpy(),
        np.zeros((1, 1, 3)),
    )
    reference = crop_points_from_normalised(sample["reference"].numpy(), TINY_ENCDEC.input_size)
    covariances = []
    for sigma in (2.0, 4.0):
        config = dataclasses.replace(TINY_ENCDEC, reference_sigma_px=sigma)
        pipeline = EncDecPipeline(None, torch.nn.Identity(), config)
        assert pipeline.reference_sigma_px == sigma
        covariances.append(pipeline._pose(crop, camera, 0.0, 0.8, reference).covariance[:2, :2])
    np.testing.assert_allclose(covariances[1], 4.0 * covariances[0], rtol=1e-6)
    explicit = EncDecPipeline(None, torch.nn.Identity(), TINY_ENCDEC, reference_sigma_px=4.0)
    np.testing.assert_allclose(
        explicit._pose(crop, camera, 0.0, 0.8, reference).covariance[:2, :2], covariances[1]
    )
    # the yaw σ likewise: the checkpoint's, over the crop's confidence (floored), unless one is given
    for sigma in (2.0, 6.0):
        config = dataclasses.replace(TINY_ENCDEC, yaw_sigma_deg=sigma)
        pipeline = EncDecPipeline(None, torch.nn.Identity(), config)
        for confidence in (0.8, 0.01):
            yaw_variance = pipeline._pose(crop, camera, 0.0, confidence, reference).covariance[2, 2]
            expected = min(sigma / max(confidence, 0.05), 90.0)  # floored confidence, capped σ
            assert math.degrees(math.sqrt(yaw_variance)) == pytest.approx(expected)
    explicit = EncDecPipeline(None, torch.nn.Identity(), config, yaw_sigma_deg=1.0)
    assert math.degrees(math.sqrt(explicit._pose(crop, camera, 0.0, 0.5, reference).covariance[2, 2])) == (
        pytest.approx(2.0)
    )


class _RecordingOutline:
    """An outline stage that moves nothing and records the priors it was given."""

    def __init__(self) -> None:
        from patriot.pipelines.outline import OutlineConfig

        self.priors: list = []
        self.config = OutlineConfig()  # the defaults: no rival-type comparison after refine()

    def refine(self, poses, images, cameras, priors=None):
        from patriot.pipelines.outline import OutlineResult, OutlineWork

        self.priors.append(priors)
        return OutlineResult(poses, OutlineWork())


@pytest.mark.parametrize("track_priors", [True, False])
def test_the_outline_stage_starts_from_the_tracker_predictions_too(track_priors):
    """Where the network's heading is too far off for the edge search, the tracker's prediction is
    the outline stage's second start: the pipeline hands the runner's hints on (as hrnet does)."""
    from patriot.data.rendered import FrameSet
    from patriot.records import DeckPose

    outline = _RecordingOutline()
    pipeline = EncDecPipeline(
        None, torch.nn.Identity(), TINY_ENCDEC, outline=outline, track_priors=track_priors
    )
    assert pipeline.uses_track_hints is track_priors  # what the runner reads to pass its predictions
    pose = _camera_pose("fixed_fwd", 100.0, 0.0, [100, 100, 400, 250])
    pipeline.camera_poses = lambda images, cameras: ([pose], {"detector": 0.0, "yaw": 0.0})
    prediction = DeckPose("T1", "fa18", 100.2, 0.1, 3.0, 0.9, np.eye(3) * 0.01, wings="spread")
    frame_set = FrameSet(frame=0, t=0.0, image_paths={})
    estimate = pipeline.process(
        frame_set, {}, {"fixed_fwd": np.zeros((4, 4, 3), np.uint8)}, hints=[prediction]
    )
    assert len(estimate.poses) == 1
    assert outline.priors == ([[prediction]] if track_priors else [None])
