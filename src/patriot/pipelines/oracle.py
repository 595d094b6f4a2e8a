"""The ``oracle`` pipeline: the true keypoints (visible ones only) plus Gaussian pixel noise, through
the same solvers as the networks — the accuracy limit of the geometry (SPEC 5). An aircraft with
fewer than ``min_keypoints`` visible in a camera is not solved there: its visible keypoints go to
the tracker as they are (``FrameEstimate.unsolved``, pixel σ = the noise). People and tractors
come from their labelled boxes with the same noise on each edge, placed by
:mod:`patriot.pipelines.ground_assets`. Where the dataset's images exist, each person whose head
is in a box is read for the jersey by the image pipelines' classifier
(:func:`patriot.pipelines.jersey.classify_jersey`) inside that labelled box, so the role's
accuracy is the classifier's alone, the boxes perfect, and each vehicle's pose is refined by its
outline (:mod:`patriot.pipelines.vehicle_outline`), as in the image pipelines. Only the cameras
with such a box are read (``stage_seconds["read_images"]``); a labels-only dataset gets no roles
and the vehicles' poses from their boxes."""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np

from patriot.assets import aircraft_classes
from patriot.choices import DEFAULT_SOLVER, Solver
from patriot.data.rendered import FrameSet
from patriot.geometry.camera import Camera
from patriot.pipelines.base import FrameEstimate
from patriot.pipelines.ground_assets import (
    PERSON_CLASS,
    GroundAssetPlacer,
    GroundBox,
    GroundConfig,
    add_ground_assets,
    boxes_from_truth,
)
from patriot.pipelines.solving import estimate_from_keypoints
from patriot.records import Keypoints

# the pixel σ of an unsolved keypoint with noise_px = 0: the truth's own rounding (the renderer's
# keypoints are exact to well under a pixel), so a noise-free oracle's measurements keep a finite weight
MIN_SIGMA_PX = 0.1


class OraclePipeline:
    """True visible keypoints + N(0, noise_px²) per coordinate → solver → poses.

    The noise is drawn from a generator seeded per frame, so a run is reproducible. ``roles``:
    read the jerseys in the dataset's images where they exist (module docstring).
    """

    needs_images = False

    def __init__(
        self,
        noise_px: float = 0.5,
        solver: Solver = DEFAULT_SOLVER,
        seed: int = 0,
        min_keypoints: int = 4,
        roles: bool = True,
    ):
        self.noise_px = float(noise_px)
        self.solver = solver
        self.seed = int(seed)
        self.min_keypoints = int(min_keypoints)
        self.name = "oracle"
        self._aircraft = set(aircraft_classes())
        # truth boxes: their edges are known to the noise (and the half pixel of the id image's
        # grid); every labelled person box is a person, so no height check and no birth evidence
        # (the oracle's people follow PERSON_LIFECYCLE, by hits)
        self.ground = GroundAssetPlacer(
            GroundConfig(
                edge_sigma_px=max(self.noise_px, 0.5),
                edge_sigma_fraction=0.0,
                roles=roles,
                person_height=None,
                person_evidence=None,
            )
        )

    def keypoints(self, frame_set: FrameSet) -> list[Keypoints]:
        """The frame's noisy visible true keypoints, one set per aircraft per camera with at least
        ``min_keypoints`` visible."""
        return self._noisy_sets(frame_set, few=False)

    def few_keypoints(self, frame_set: FrameSet) -> list[Keypoints]:
        """The same for the aircraft seen with 1 to ``min_keypoints`` − 1 visible keypoints in a
        camera (their noise drawn from a stream of its own, so the solved sets' noise is unchanged)."""
        return self._noisy_sets(frame_set, few=True)

    def _noisy_sets(self, frame_set: FrameSet, few: bool) -> list[Keypoints]:
        rng = np.random.default_rng([self.seed, frame_set.frame, 2] if few else [self.seed, frame_set.frame])
        sets = []
        for truth in frame_set.keypoints:
            if truth.class_name not in self._aircraft:
                continue
            visible = truth.visibility == 2
            count = int(visible.sum())
            if (0 < count < self.min_keypoints) if few else (count >= self.min_keypoints):
                xy = truth.xy + rng.normal(0.0, self.noise_px, truth.xy.shape)
                sets.append(
                    Keypoints(truth.camera, truth.class_name, xy, visible.astype(float), truth.asset_id)
                )
        return sets

    def process(
        self, frame_set: FrameSet, cameras: dict[str, Camera], images: dict[str, np.ndarray] | None = None
    ) -> FrameEstimate:
        start = time.perf_counter()
        keypoint_sets = self.keypoints(frame_set)
        stages = {"keypoints": time.perf_counter() - start}
        estimate = estimate_from_keypoints(
            frame_set,
            cameras,
            keypoint_sets,
            self.solver,
            stages,
            unsolved=self.few_keypoints(frame_set),
            keypoint_sigma_px=max(self.noise_px, MIN_SIGMA_PX),
        )
        rng = np.random.default_rng([self.seed, frame_set.frame, 1])
        boxes = boxes_from_truth(frame_set, cameras, self.noise_px, rng)
        if images is None:
            start = time.perf_counter()
            images = self.label_images(frame_set, boxes)
            estimate.stage_seconds["read_images"] = time.perf_counter() - start
        return add_ground_assets(estimate, self.ground, boxes, cameras, images)

    def label_images(self, frame_set: FrameSet, boxes: list[GroundBox]) -> dict[str, np.ndarray]:
        """The time step's images (camera → (H, W, 3) uint8 BGR, OpenCV's ``imread``) of the
        cameras where a person's head is in its box (with ``roles``) or a vehicle has a box (with
        the vehicle outline fit), those that exist on disk."""
        config = self.ground.config
        wanted = set()
        for box in boxes:
            if box.class_name == PERSON_CLASS:
                if config.roles and box.ends is not None and box.ends.top:
                    wanted.add(box.camera)
            elif config.vehicle_outline.enabled:
                wanted.add(box.camera)
        if frame_set.images is not None:  # decoded frames given with the labels
            return {name: image for name, image in frame_set.images.items() if name in wanted}
        images = {}
        for camera in sorted(wanted):
            path = frame_set.image_paths.get(camera)
            image = (
                None if path is None or not Path(path).is_file() else cv2.imread(str(path), cv2.IMREAD_COLOR)
            )
            if image is not None:
                images[camera] = image
        return images
