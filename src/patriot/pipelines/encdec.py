"""The ``encdec`` pipeline (SPEC 5, the paper's second pipeline): Faster R-CNN → the
encoder-decoder's yaw bins on each aircraft crop, position from the crop on the deck → per-camera
poses → fusion across cameras (:func:`patriot.tracking.fusion.cluster_camera_poses`,
:func:`~patriot.tracking.fusion.fuse_cluster`) → each fused pose refined on the aircraft's outline
(:mod:`patriot.pipelines.outline`, unless built with ``outline=False``), from the pose and, where
that fit is not trusted, from the tracker's prediction (``track_priors``; the runner passes its
predictions as ``hints``): a network heading 15° off is outside the edge search's reach, a track
kept right by earlier fits is not.

Position (``position=``):

- ``"reference"`` (default, our addition): the network also predicts where the aircraft's
  reference point (its model origin on the deck) appears in the crop; that pixel's ray meets the
  deck, z = 0. No point of the box lies above the reference point in general, so every box mode
  below is metres off even with perfect boxes (``benchmarks/encdec_position.py``: 2–6 m median on
  the renderer's own boxes, ``benchmarks/results/encdec_position_val.json``).
- ``"center"`` (the paper): the DLT ray of the box centre intersected with the deck, z = 0. The box
  centre is a point on the aircraft about half its height up, so this lands behind the aircraft.
- ``"bottom"``: the ray of the box's bottom-centre (the lowest visible point, near the ground
  contact) intersected with z = 0.
- ``"center-plane"``: the box-centre ray intersected with the plane z = ``plane_fraction`` × the
  aircraft's height (the box centre's typical height).

Yaw: the network predicts the yaw relative to the viewing ray through the crop centre
(:class:`patriot.data.coco_dataset.YawCropDataset`); the ray's deck azimuth is added back.
Each per-camera pose carries a covariance: the position from the pixel's σ (``reference_sigma_px``
crop pixels, by default the checkpoint's own validation σ, see
:class:`patriot.models.encdec.EncDecConfig`; or ``box_sigma`` × the box size) through the
pixel→deck Jacobian (central differences of :func:`patriot.geometry.camera.pixels_to_deck`), the
yaw from ``yaw_sigma_deg / confidence`` (by default the checkpoint's validation σ too: both σs from
the validation errors' 90th percentiles, :func:`patriot.models.encdec.calibrated_sigmas`).
The confidence is detection score × winning-bin probability × reconstruction confidence
(:func:`patriot.models.encdec.reconstruction_confidence`).

Duplicates: the detector often puts several boxes on one aircraft in the close fixed cameras (the
whole aircraft and parts of it); each gives a pose a few metres off, and fusion, which never merges
two estimates of one camera, would make each a false aircraft.
Before fusing, one camera's poses (of any aircraft types) closer than ``duplicate_fraction`` × the
aircraft's length (the keypoint pipelines' rule, :data:`patriot.pipelines.solving.
DUPLICATE_FRACTION`) are cut to the one with the largest box (:func:`patriot.tracking.fusion.
suppress_duplicates`): a part box is smaller than the whole aircraft's, while the confidence did
not tell them apart.

The people and tractors the same detector pass found are placed on the deck from their boxes
(:mod:`patriot.pipelines.ground_assets`).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import torch

from patriot.assets import asset_kind, load_aircraft
from patriot.data.coco_dataset import crop_points_from_normalised, ray_azimuth_deg
from patriot.data.codecs import YawBinCodec
from patriot.data.crops import apply_affine, invert_affine
from patriot.data.rendered import FrameSet
from patriot.geometry.camera import Camera, pixels_to_deck
from patriot.models.encdec import (
    YAW_CONFIDENCE_FLOOR,
    EncDecConfig,
    crop_yaw_confidence,
    reconstruction_confidence,
)
from patriot.pipelines.base import FrameEstimate
from patriot.pipelines.ground_assets import GroundAssetPlacer, add_ground_assets, boxes_from_detections
from patriot.pipelines.outline import OutlineConfig, OutlineRefiner, outline_refiner
from patriot.pipelines.outline_stage import refine_estimate_poses
from patriot.pipelines.solving import DUPLICATE_FRACTION, duplicate_radii
from patriot.pipelines.topdown import (
    Crop,
    DetectorStage,
    crop_detections,
    crops_tensor,
    load_top_down,
)
from patriot.records import DeckPose, Detections, wrap_deg
from patriot.runtime import Runtime
from patriot.tracking.fusion import cluster_camera_poses, fuse_cluster, suppress_duplicates

POSITION_MODES = ("reference", "center", "bottom", "center-plane")
BOX_MODES = POSITION_MODES[1:]


def box_reference_pixel(box: np.ndarray, mode: str) -> np.ndarray:
    """The pixel (2,) of a box [x0, y0, x1, y1] whose ray gives the position in a box ``mode``."""
    x0, y0, x1, y1 = (float(v) for v in box)
    if mode == "bottom":
        return np.array([(x0 + x1) / 2, y1])
    return np.array([(x0 + x1) / 2, (y0 + y1) / 2])


def _box_area(box: list[float]) -> float:
    """A box [x0, y0, x1, y1]'s area in pixels²."""
    return max(box[2] - box[0], 0.0) * max(box[3] - box[1], 0.0)


def pixel_position(
    camera: Camera, pixel: np.ndarray, z: float, pixel_sigma: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Where the ray of ``pixel`` (2,) meets the plane at height ``z`` → deck (x, y) (2,) in metres
    and its (2, 2) covariance from the pixel's σ (2,) through the pixel→deck Jacobian."""
    step = 0.5
    probes = np.asarray(pixel, dtype=float) + np.array([[0, 0], [step, 0], [-step, 0], [0, step], [0, -step]])
    deck = pixels_to_deck(camera, probes, z)
    jacobian = np.column_stack([(deck[1] - deck[2]) / (2 * step), (deck[3] - deck[4]) / (2 * step)])
    return deck[0], jacobian @ np.diag(np.square(pixel_sigma)) @ jacobian.T


def box_position(
    camera: Camera, box: np.ndarray, mode: str = "center", plane_height: float = 0.0, box_sigma: float = 0.1
) -> tuple[np.ndarray, np.ndarray]:
    """A box → the deck position (2,) in metres and its (2, 2) covariance (m²), by a box ``mode``.

    ``plane_height`` is the height (m) of the plane the ray meets (used by "center-plane"; the
    other modes meet the deck, z = 0). The pixel's σ is ``box_sigma`` × the box width / height.
    """
    if mode not in BOX_MODES:
        raise ValueError(f"box position must be one of {BOX_MODES}, got {mode!r}")
    z = plane_height if mode == "center-plane" else 0.0
    size = np.array([max(box[2] - box[0], 1.0), max(box[3] - box[1], 1.0)])
    return pixel_position(camera, box_reference_pixel(box, mode), z, box_sigma * size)


class EncDecPipeline:
    """Detector → encoder-decoder yaw + position → per-camera poses → fusion."""

    needs_images = True

    def __init__(
        self,
        detector: DetectorStage,
        model: torch.nn.Module,
        config: EncDecConfig,
        *,
        position: str = "reference",
        plane_fraction: float = 0.4,
        reference_sigma_px: float | None = None,
        padding: float = 1.15,
        box_sigma: float = 0.1,
        yaw_sigma_deg: float | None = None,
        gate_m: float = 5.0,
        duplicate_fraction: float = DUPLICATE_FRACTION,
        batch_size: int = 64,
        outline: OutlineRefiner | None = None,
        track_priors: bool = True,
    ):
        if position not in POSITION_MODES:
            raise ValueError(f"position must be one of {POSITION_MODES}, got {position!r}")
        self.name = "encdec"
        self.outline = outline  # refines the fused poses against the images (pipelines/outline.py)
        self.uses_track_hints = track_priors  # the runner then passes the tracker's predictions
        self.detector, self.model, self.config = detector, model.eval(), config
        self.codec = YawBinCodec(config.num_bins, config.overlap)
        self.position, self.plane_fraction, self.padding = position, plane_fraction, padding
        # the checkpoint's own validation σ unless one is given
        self.reference_sigma_px = (
            config.reference_sigma_px if reference_sigma_px is None else reference_sigma_px
        )
        self.box_sigma = box_sigma
        self.yaw_sigma_deg = config.yaw_sigma_deg if yaw_sigma_deg is None else yaw_sigma_deg
        self.gate_m, self.batch_size = gate_m, batch_size
        self.duplicate_fraction = duplicate_fraction
        self.ground = GroundAssetPlacer()  # people and vehicles from the detector's boxes
        self.ground_detections: dict[str, Detections] = {}  # the last detector pass's, by camera

    @torch.no_grad()
    def camera_poses(
        self, images: dict[str, np.ndarray], cameras: dict[str, Camera]
    ) -> tuple[list[DeckPose], dict[str, float]]:
        """Per-camera poses (``camera`` set) of the detected aircraft, and stage seconds."""
        detections = self.detector(images)
        self.ground_detections = getattr(self.detector, "last_ground", {})  # a stand-in may have none
        detected = time.perf_counter()
        detector_seconds = self.detector.last_seconds  # its own clock: shared detections cost it once
        side = self.config.input_size
        crops = crop_detections(images, detections, (side, side), self.padding)
        poses: list[DeckPose] = []
        for first in range(0, len(crops), self.batch_size):
            chunk = crops[first : first + self.batch_size]
            tensor = crops_tensor(chunk, self.detector.device)
            outputs = self.model(tensor)
            relative, bin_probability = self.codec.decode(
                outputs["bin_logits"].float().cpu().numpy(), outputs["bin_offsets"].float().cpu().numpy()
            )
            scale = self.config.reconstruction_scale
            rec_conf = reconstruction_confidence(outputs, tensor, scale).cpu().numpy()
            reference = crop_points_from_normalised(outputs["reference"].float().cpu().numpy(), side)
            for k, crop in enumerate(chunk):
                confidence = float(crop_yaw_confidence(bin_probability[k], rec_conf[k]))
                pose = self._pose(crop, cameras[crop.camera], float(relative[k]), confidence, reference[k])
                if pose is not None:  # None: the ray misses the deck (above the horizon)
                    poses.append(pose)
        done = time.perf_counter()
        return poses, {"detector": detector_seconds, "yaw": done - detected}

    def _pose(
        self,
        crop: Crop,
        camera: Camera,
        yaw_relative: float,
        yaw_confidence: float,
        reference_crop_xy: np.ndarray | None = None,
    ) -> DeckPose | None:
        """One crop's pose; ``reference_crop_xy`` (2,) is the predicted reference point in crop px."""
        if self.position == "reference":
            if reference_crop_xy is None:
                raise ValueError("position 'reference' needs the network's reference point")
            pixel = apply_affine(invert_affine(crop.affine), reference_crop_xy)
            crop_px_per_image_px = abs(float(np.linalg.det(crop.affine[:, :2]))) ** 0.5
            sigma = self.reference_sigma_px / crop_px_per_image_px
            xy, position_cov = pixel_position(camera, pixel, 0.0, np.array([sigma, sigma]))
        else:
            height = load_aircraft(crop.class_name).height * self.plane_fraction
            xy, position_cov = box_position(camera, crop.box, self.position, height, self.box_sigma)
        if not (np.isfinite(xy).all() and np.isfinite(position_cov).all()):
            return None
        centre = np.array([(crop.box[0] + crop.box[2]) / 2, (crop.box[1] + crop.box[3]) / 2])
        yaw = float(wrap_deg(yaw_relative + ray_azimuth_deg(camera, centre)))
        covariance = np.zeros((3, 3))
        covariance[:2, :2] = position_cov
        yaw_sigma = self.yaw_sigma_deg / max(yaw_confidence, YAW_CONFIDENCE_FLOOR)
        covariance[2, 2] = math.radians(min(yaw_sigma, 90.0)) ** 2
        return DeckPose(
            id=f"{crop.camera}#{crop.index}",
            class_name=crop.class_name,
            x=float(xy[0]),
            y=float(xy[1]),
            yaw_deg=yaw,
            confidence=float(crop.score * yaw_confidence),
            covariance=covariance,
            camera=crop.camera,
            box=tuple(round(float(v), 2) for v in crop.box),
        )

    def without_duplicates(self, camera_poses: list[DeckPose]) -> list[DeckPose]:
        """``camera_poses`` less one camera's second poses of an aircraft (see the module's
        docstring): within ``duplicate_fraction`` × the aircraft's length, of any aircraft types,
        the largest box stays."""
        if self.duplicate_fraction <= 0.0:
            return camera_poses
        radii = duplicate_radii(camera_poses, self.duplicate_fraction)
        rank = [-_box_area(pose.box) for pose in camera_poses]
        kept = suppress_duplicates(camera_poses, radii, rank, kind=asset_kind)
        return [camera_poses[i] for i in kept]

    def process(
        self,
        frame_set: FrameSet,
        cameras: dict[str, Camera],
        images: dict[str, np.ndarray] | None,
        hints: list[DeckPose] | None = None,
    ) -> FrameEstimate:
        """One time step; ``hints``: the tracker's predicted poses, the outline stage's second
        starts (with ``track_priors``)."""
        if images is None:
            raise ValueError("the encdec pipeline needs the camera images")
        camera_poses, stages = self.camera_poses(images, cameras)
        fuse_start = time.perf_counter()
        camera_poses = self.without_duplicates(camera_poses)
        fused = [
            fuse_cluster([camera_poses[i] for i in cluster])
            for cluster in cluster_camera_poses(camera_poses, gate_m=self.gate_m)
        ]
        stages["fusion"] = time.perf_counter() - fuse_start
        priors = hints if self.uses_track_hints else None
        counts: dict[str, int] = {}
        fused = refine_estimate_poses(self.outline, fused, images, cameras, stages, priors, counts)
        estimate = FrameEstimate(
            frame=frame_set.frame,
            t=frame_set.t,
            poses=fused,
            camera_poses=camera_poses,
            stage_seconds=stages,
            stage_counts=counts,
        )
        people_and_vehicles = boxes_from_detections(self.ground_detections)  # the same detector pass
        return add_ground_assets(estimate, self.ground, people_and_vehicles, cameras, images)


def build_encdec_pipeline(
    *,
    checkpoint: str | Path | None = None,
    detector_checkpoint: str | Path | None = None,
    device: str = "auto",
    position: str = "reference",
    score_threshold: float = 0.3,
    max_detections: int = 10,
    batch_cameras: bool = True,
    outline: bool | OutlineConfig = True,
    track_priors: bool = True,
    runtime: Runtime = "torch",
    people_detector: bool = True,
    people_checkpoint: str | Path | None = None,
) -> EncDecPipeline:
    """The ``encdec`` pipeline from the shipped weights (``weights/detector.pt``, ``weights/encdec.pt``)
    or the given checkpoints. It solves no keypoints, so it takes no ``solver``.
    ``outline``: refine the fused poses against the images (:mod:`patriot.pipelines.outline`), also
    from the tracker's predictions with ``track_priors``. ``runtime``: torch or ONNX Runtime
    (:mod:`patriot.runtime`). ``people_detector``: the person boxes from the people detector
    (``people_checkpoint``, else the shipped ``weights/people.pt`` when present;
    :mod:`patriot.pipelines.people_stage`); False: from the detector."""
    detector, model, config, _ = load_top_down(
        "encdec",
        checkpoint,
        detector_checkpoint,
        device,
        runtime,
        score_threshold=score_threshold,
        max_detections=max_detections,
        batch_cameras=batch_cameras,
        people_detector=people_detector,
        people_checkpoint=people_checkpoint,
    )
    return EncDecPipeline(
        detector,
        model,
        config,
        position=position,
        outline=outline_refiner(outline),
        track_priors=track_priors,
    )
