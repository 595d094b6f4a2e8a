"""The ``hrnet`` pipeline (SPEC 5): Faster R-CNN → HRNet top-down keypoints on each aircraft crop →
the keypoint solver (``deck`` or the paper's ``pnp-svd``) → fusion across cameras.

Per time step: one detector pass over all cameras, one HRNet pass over all crops, heatmaps decoded
with DARK sub-pixel refinement (:class:`patriot.data.codecs.HeatmapCodec`), averaged with the
estimate from the mirrored crop (:mod:`patriot.pipelines.flip_test`, on by default), keypoints mapped
back through each crop's affine; each keypoint's heatmap peak is its confidence (the solver's weight),
keypoints below ``min_keypoint_confidence`` are dropped; an aircraft detection with fewer than
``min_keypoints`` left is not solved, its keypoints go to the tracker as they are
(``FrameEstimate.unsolved``; not those of crops at a track's prediction). Then :func:`patriot.pipelines.solving.solve_keypoint_sets` and the outline refinement
of each fused pose (:mod:`patriot.pipelines.outline`, unless built with ``outline=False``). The
people and tractors the same detector pass found are placed on the deck from their boxes
(:mod:`patriot.pipelines.ground_assets`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import torch

from patriot.assets import aircraft_classes, load_aircraft
from patriot.data.coco_dataset import flip_permutation
from patriot.data.codecs import HeatmapCodec
from patriot.data.crops import apply_affine, invert_affine
from patriot.data.rendered import FrameSet
from patriot.errors import PatriotError
from patriot.geometry.camera import Camera
from patriot.models.hrnet import HRNetConfig
from patriot.pipelines.base import FrameEstimate
from patriot.pipelines.detector_rotation import DetectorRotation
from patriot.pipelines.flip_test import merge_estimates, unflip_keypoints
from patriot.pipelines.ground_assets import GroundAssetPlacer, add_ground_assets, boxes_from_detections
from patriot.pipelines.ground_tiles import tile_layout
from patriot.pipelines.outline import OutlineConfig, OutlineRefiner, outline_refiner
from patriot.pipelines.solving import estimate_from_keypoints
from patriot.pipelines.topdown import (
    Crop,
    DetectorStage,
    crop_boxes,
    crop_detections,
    crops_tensor,
    load_top_down,
)
from patriot.pipelines.track_hints import TrackHint, add_hint_boxes, agrees_with_hint, project_hints
from patriot.records import DeckPose, Detections, Keypoints
from patriot.runtime import Runtime
from patriot.tracking.association import position_sigma_m

# The detector rotation (``detector_cameras``) trusts a track's prediction for a crop in place of the
# detector while its position is known to this (the larger σ of its covariance, metres): a crop
# padded by a quarter around a 10–20 m aircraft takes a metre's error in its stride, while a new
# track's prediction (its velocity a guess) or a coasting one's can be metres off, and the cameras
# that may see such an aircraft are searched by the detector too.
ROTATION_MAX_SIGMA_M = 1.0
# Such an aircraft may be this many σ of its position from the prediction: the cameras that see its
# model there are searched (2: a position error 2σ along the worse axis is a 1-in-20 event).
UNSURE_SPREAD_SIGMAS = 2.0


class HRNetPipeline:
    """Detector → HRNet keypoints → solver. ``refine`` picks the heatmap decoder ("dark",
    "quadratic", "argmax"); ``batch_size`` bounds the crops per HRNet forward pass;
    ``flip_permutation`` (k,) (the keypoint set's left/right swap) turns on flip testing, which
    doubles the keypoint stage's cost; None turns it off. ``track_hints``: crop where the tracker
    expects an aircraft the detector missed, keeping the keypoints when their median distance to
    the projected model is within ``hint_agreement`` × the box diagonal. ``refine_passes``: times
    each set is re-cropped around its own keypoints and estimated again (each pass costs one more
    keypoint-network pass). ``outline``: refines the fused poses against the images
    (:mod:`patriot.pipelines.outline`); None keeps the solver's poses. ``detector_cameras``: run
    the detector on this many cameras a time step, in turn, and crop the others where the tracker
    expects its aircraft (:mod:`patriot.pipelines.detector_rotation`; needs ``track_hints``);
    None: every camera every step. ``refine_track_crops``: False skips the ``refine_passes`` of
    the crops at the tracks' predictions, whose box is already the projected model's, as tight as
    a keypoint box (a keypoint pass per tracked aircraft and camera saved)."""

    needs_images = True

    def __init__(
        self,
        detector: DetectorStage,
        keypoint_model: torch.nn.Module,
        config: HRNetConfig,
        *,
        solver: str = "deck",
        refine: str = "dark",
        padding: float = 1.25,
        min_keypoint_confidence: float = 0.2,
        min_keypoints: int = 4,
        batch_size: int = 32,
        flip_permutation: np.ndarray | None = None,
        flip_agreement_px: float = 4.0,
        track_hints: bool = True,
        hint_agreement: float = 0.15,
        refine_passes: int = 1,
        outline: OutlineRefiner | None = None,
        detector_cameras: int | None = None,
        refine_track_crops: bool = True,
    ):
        self.name = "hrnet"
        self.detector, self.model, self.config = detector, keypoint_model.eval(), config
        self.codec = HeatmapCodec(config.input_size, config.stride, config.sigma)
        self.solver, self.refine, self.padding = solver, refine, padding
        self.min_keypoint_confidence, self.min_keypoints = min_keypoint_confidence, min_keypoints
        self.batch_size = batch_size
        self.flip_permutation, self.flip_agreement_px = flip_permutation, flip_agreement_px
        self.uses_track_hints, self.hint_agreement = track_hints, hint_agreement
        self.refine_passes = refine_passes
        self.outline = outline
        if detector_cameras is not None and not track_hints:
            raise PatriotError("hrnet: detector_cameras needs track_hints (the crops of the other cameras)")
        self.rotation = DetectorRotation(detector_cameras)
        self.refine_track_crops = refine_track_crops
        self.ground = GroundAssetPlacer()  # people and vehicles from the detector's boxes
        self.ground_detections: dict[str, Detections] = {}  # the last detector pass's, by camera
        # the last pass's aircraft detections with too few keypoints to solve (not those cropped at
        # a track's prediction: a hidden aircraft's crop must not confirm its own track)
        self.few_keypoint_sets: list[Keypoints] = []

    @torch.no_grad()
    def keypoints(
        self,
        images: dict[str, np.ndarray],
        cameras: dict[str, Camera] | None = None,
        hints: list[DeckPose] | None = None,
    ) -> tuple[list[Keypoints], dict[str, float]]:
        """Each camera's image (BGR uint8) → keypoint sets in image pixels, and stage seconds.

        ``hints`` (the tracker's predicted poses, with ``cameras``) add crops where the detector
        found nothing (:mod:`patriot.pipelines.track_hints`); with ``refine_passes`` each set is
        cropped again around its own keypoints (a box that fits the aircraft better than the
        detector's) and re-estimated."""
        projected = project_hints(hints, cameras) if hints and cameras is not None else {}
        searched = self.rotation.cameras(
            list(images),
            tracking=any(pose.class_name in aircraft_classes() for pose in hints or []),
            also=self._cameras_of_unsure_tracks(hints, cameras) if cameras is not None else (),
        )
        detections = self.detector({name: images[name] for name in searched})
        self.ground_detections = getattr(self.detector, "last_ground", {})  # a stand-in may have none
        detected = time.perf_counter()
        detector_seconds = self.detector.last_seconds  # its own clock: shared detections cost it once
        for name in images:  # cameras left out this turn: only the tracks' crops
            detections.setdefault(name, Detections(name, np.zeros((0, 4)), np.zeros(0), []))
        from_hints: dict[tuple[str, int], TrackHint] = {}
        if projected:
            detections, from_hints = add_hint_boxes(detections, projected)
        crops = crop_detections(images, detections, self.config.input_size, self.padding)
        found = self._estimate(crops)
        for _ in range(self.refine_passes):
            again = {
                key: box
                for key, (xy, conf, _) in found.items()
                if (self.refine_track_crops or key not in from_hints)
                and (box := _keypoint_box(xy, conf)) is not None
            }
            found.update(
                self._estimate(crop_boxes(images, again, detections, self.config.input_size, self.padding))
            )
        sets: list[Keypoints] = []
        self.few_keypoint_sets = []
        for crop in crops:
            key = (crop.camera, crop.index)
            xy, conf, box = found[key]
            if (conf > 0).sum() < self.min_keypoints:
                if key not in from_hints and crop.class_name in aircraft_classes() and (conf > 0).any():
                    source = f"{crop.camera}#{crop.index}"
                    self.few_keypoint_sets.append(
                        Keypoints(crop.camera, crop.class_name, xy, conf, source, box)
                    )
                continue
            hint = from_hints.get(key)
            if hint is not None and not agrees_with_hint(xy, conf, hint, self.hint_agreement):
                continue
            source = f"{crop.camera}#{crop.index}" + (f"@{hint.track_id}" if hint is not None else "")
            sets.append(Keypoints(crop.camera, crop.class_name, xy, conf, source, box))
        done = time.perf_counter()
        return sets, {"detector": detector_seconds, "keypoints": done - detected}

    def _cameras_of_unsure_tracks(self, hints: list[DeckPose] | None, cameras: dict[str, Camera]) -> set[str]:
        """The cameras that may see a tracked aircraft whose predicted position is known only to
        more than ``ROTATION_MAX_SIGMA_M`` (a new track's velocity, or a coasting one's pose, is a
        guess): where its model projects at the predicted pose or ``UNSURE_SPREAD_SIGMAS`` σ from
        it along either axis of its position covariance. The detector searches them this step."""
        unsure = []
        for pose in hints or []:
            if pose.class_name not in aircraft_classes():
                continue
            if pose.covariance is None:
                unsure.append(pose)  # no covariance: nothing says the prediction can be trusted
                continue
            covariance = np.asarray(pose.covariance, float)[:2, :2]
            if position_sigma_m(covariance) <= ROTATION_MAX_SIGMA_M:
                continue
            variances, axes = np.linalg.eigh(covariance)
            unsure.append(pose)
            for variance, axis in zip(variances, axes.T, strict=True):
                step = UNSURE_SPREAD_SIGMAS * math.sqrt(max(variance, 0.0)) * axis
                for sign in (-1.0, 1.0):
                    x, y = pose.x + sign * step[0], pose.y + sign * step[1]
                    unsure.append(dataclasses.replace(pose, x=float(x), y=float(y)))
        projected = project_hints(unsure, cameras) if unsure else {}
        return {name for name, found in projected.items() if found}

    def _estimate(
        self, crops: list[Crop]
    ) -> dict[tuple[str, int], tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Crops → per (camera, detection index): keypoints (k, 2) in image pixels, their
        confidences (k,) (0 below ``min_keypoint_confidence``) and the box (4,) cropped."""
        out = {}
        for first in range(0, len(crops), self.batch_size):
            chunk = crops[first : first + self.batch_size]
            crop_xy, confidence = self._crop_keypoints(crops_tensor(chunk, self.detector.device))
            for crop, xy, conf in zip(chunk, crop_xy, confidence, strict=True):
                conf = np.where(conf >= self.min_keypoint_confidence, conf, 0.0)
                out[(crop.camera, crop.index)] = (
                    apply_affine(invert_affine(crop.affine), xy),
                    conf,
                    crop.box,
                )
        return out

    def _crop_keypoints(self, batch: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3, H, W) crops → keypoints (n, k, 2) in crop pixels and confidences (n, k). With the
        flip test the crops and their mirror images go through the network in one pass (2n crops:
        one ONNX Runtime call in place of two, about 6 % less time for a live step's few crops)."""
        if self.flip_permutation is None:
            return self.codec.decode(self.model(batch).float().cpu().numpy(), self.refine)
        count = len(batch)
        heatmaps = self.model(with_mirror_images(batch)).float().cpu().numpy()
        xy, confidence = self.codec.decode(heatmaps, self.refine)
        flip_xy, flip_confidence = unflip_keypoints(
            xy[count:], confidence[count:], batch.shape[-1], self.flip_permutation
        )
        return merge_estimates(
            xy[:count], confidence[:count], flip_xy, flip_confidence, self.flip_agreement_px
        )

    def process(
        self,
        frame_set: FrameSet,
        cameras: dict[str, Camera],
        images: dict[str, np.ndarray] | None,
        hints: list[DeckPose] | None = None,
    ) -> FrameEstimate:
        """One time step; ``hints`` are the tracker's predicted poses (used when ``use_track_hints``)."""
        if images is None:
            raise ValueError("the hrnet pipeline needs the camera images")
        hints = hints if self.uses_track_hints else None
        keypoint_sets, stages = self.keypoints(images, cameras, hints)
        people_and_vehicles = boxes_from_detections(self.ground_detections)  # the same detector pass
        estimate = estimate_from_keypoints(
            frame_set,
            cameras,
            keypoint_sets,
            self.solver,
            stages,
            priors=hints,
            images=images,
            outline=self.outline,
            unsolved=self.few_keypoint_sets,
        )
        return add_ground_assets(estimate, self.ground, people_and_vehicles, cameras, images)


def with_mirror_images(batch: torch.Tensor) -> torch.Tensor:
    """(n, 3, H, W) crops → (2n, 3, H, W): the crops, then each mirrored left-right (the flip test's
    inputs; the same values as ``torch.cat([batch, batch.flip(-1)])``). On the CPU one NumPy
    concatenation of the batch and its reversed view: torch's ``flip`` of a float batch took
    about ten times as long as the copy."""
    if batch.device.type != "cpu":
        return torch.cat([batch, batch.flip(-1)])
    array = batch.numpy()
    return torch.from_numpy(np.concatenate([array, array[..., ::-1]]))


def _keypoint_box(xy: np.ndarray, confidence: np.ndarray, min_keypoints: int = 4) -> np.ndarray | None:
    """The box [x0, y0, x1, y1] of the found keypoints (k, 2) grown by a tenth each way (the
    training boxes are the aircraft's outline, a little larger than its keypoints' hull), or None
    with fewer than ``min_keypoints``."""
    found = xy[confidence > 0]
    if len(found) < min_keypoints:
        return None
    low, high = found.min(axis=0), found.max(axis=0)
    margin = 0.1 * (high - low)
    return np.concatenate([low - margin, high + margin])


def build_hrnet_pipeline(
    *,
    solver: str = "deck",
    checkpoint: str | Path | None = None,
    detector_checkpoint: str | Path | None = None,
    device: str = "auto",
    score_threshold: float = 0.3,
    max_detections: int = 10,
    batch_cameras: bool = True,
    refine: str = "dark",
    flip_test: bool = True,
    track_hints: bool = True,
    refine_passes: int = 1,
    outline: bool | OutlineConfig = True,
    runtime: Runtime = "torch",
    detector_cameras: int | None = None,
    refine_track_crops: bool = True,
    share_detections: bool = True,
    ground_tiles: tuple[int, int] | str | None = None,
    people_detector: bool = True,
    people_checkpoint: str | Path | None = None,
    people_score_threshold: float | None = None,
) -> HRNetPipeline:
    """The ``hrnet`` pipeline from the shipped weights (``weights/detector.pt``, ``weights/hrnet.pt``)
    or the given checkpoints; a missing file is a one-line error naming the `patriot train` command.
    ``runtime``: torch or ONNX Runtime (:mod:`patriot.runtime`). ``detector_cameras``: see
    :class:`HRNetPipeline`. ``share_detections``: reuse another top-down pipeline's detections of
    identical images in this process (``patriot eval``, ``patriot demo``); off where no other
    pipeline sees the frames (``patriot live``), which spares hashing every image. ``ground_tiles``
    (columns, rows) or ``"CxR"``: also search overlapping tiles of each image for people and
    tractors (:mod:`patriot.pipelines.ground_tiles`; C·R more detector passes a frame); None, the
    default: the full-frame pass only. The shipped detector scores the crew below
    ``score_threshold`` even in a 3×3 tile's 2.7× view, so tiles find few more of them
    (``benchmarks/results/people_tiles.json``). ``people_detector``: take the person boxes from the
    people detector (``people_checkpoint``, else the shipped ``weights/people.pt`` when present;
    :mod:`patriot.pipelines.people_stage`) at ``people_score_threshold`` (None: the one its
    training chose on validation); False: from the detector."""
    tiles = tile_layout(ground_tiles)  # a malformed layout is refused before any file is read
    detector, model, config, keypoint_names = load_top_down(
        "hrnet",
        checkpoint,
        detector_checkpoint,
        device,
        runtime,
        score_threshold=score_threshold,
        max_detections=max_detections,
        batch_cameras=batch_cameras,
        share=share_detections,
        ground_tiles=tiles,
        people_detector=people_detector,
        people_checkpoint=people_checkpoint,
        people_score_threshold=people_score_threshold,
    )
    # checkpoints record their keypoint set; one that does not is taken to use the F/A-18 file's
    keypoint_names = keypoint_names or list(load_aircraft("fa18").keypoint_names)
    if len(keypoint_names) != config.num_keypoints:
        raise PatriotError(
            f"hrnet checkpoint: {config.num_keypoints} heatmaps but {len(keypoint_names)} keypoint names"
        )
    permutation = flip_permutation(keypoint_names) if flip_test else None
    return HRNetPipeline(
        detector,
        model,
        config,
        solver=solver,
        refine=refine,
        flip_permutation=permutation,
        track_hints=track_hints,
        refine_passes=refine_passes,
        outline=outline_refiner(outline),
        detector_cameras=detector_cameras,
        refine_track_crops=refine_track_crops,
    )
