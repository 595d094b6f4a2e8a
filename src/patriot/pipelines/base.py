"""What every pipeline takes and returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from patriot.data.rendered import FrameSet
from patriot.geometry.camera import Camera
from patriot.records import DeckPose, Keypoints
from patriot.tracking.keypoint_measurement import KeypointMeasurement


@dataclass
class FrameEstimate:
    """A pipeline's output for one time step, before tracking.

    poses: one fused pose per asset (camera null); camera_poses: the per-camera estimates behind
    them (``camera`` set); keypoints: per-camera keypoint estimates (for keypoint errors);
    stage_seconds: wall time per stage (e.g. detector, keypoints, solver, fusion), seconds;
    stage_counts: work done per stage where a stage counts it (e.g. the outline's fits, and the
    aircraft its budget left unrefined: :func:`patriot.pipelines.outline_stage.refine_estimate_poses`).
    """

    frame: int
    t: float
    poses: list[DeckPose]
    camera_poses: list[DeckPose] = field(default_factory=list)
    keypoints: list[Keypoints] = field(default_factory=list)
    unsolved: list[KeypointMeasurement] = field(default_factory=list)
    stage_seconds: dict[str, float] = field(default_factory=dict)
    stage_counts: dict[str, int] = field(default_factory=dict)


class Pipeline(Protocol):
    """frames → poses. ``needs_images`` is False for the oracle (it reads the labels)."""

    name: str
    needs_images: bool

    def process(
        self, frame_set: FrameSet, cameras: dict[str, Camera], images: dict[str, np.ndarray] | None
    ) -> FrameEstimate: ...
