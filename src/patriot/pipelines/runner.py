"""Run a pipeline over a dataset: per-camera estimates → fused poses → tracker → poses records."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np
from tqdm import tqdm

from patriot.data.rendered import FrameSet, RenderedDataset
from patriot.data.video import VideoSource
from patriot.errors import PatriotError
from patriot.geometry.camera import Camera
from patriot.pipelines.base import FrameEstimate, Pipeline
from patriot.records import Keypoints, PosesRecord
from patriot.tracking.lifecycle import DETECTED_PERSON_LIFECYCLE, PERSON_LIFECYCLE, Lifecycle
from patriot.tracking.roles import CrewTracker
from patriot.tracking.tracker import DeckTracker, TrackerConfig


@dataclass
class RunResult:
    """A pipeline's run: tracked records (the SPEC poses file), the untracked fused records, the
    per-frame stage timings (seconds) and work counts (:attr:`FrameEstimate.stage_counts`) and the
    keypoint estimates (for keypoint errors)."""

    pipeline: str
    tracked: list[PosesRecord] = field(default_factory=list)
    fused: list[PosesRecord] = field(default_factory=list)
    timings: list[dict[str, float]] = field(default_factory=list)
    counts: list[dict[str, int]] = field(default_factory=list)
    keypoints: dict[int, list[Keypoints]] = field(default_factory=dict)


def load_images(paths: dict[str, object]) -> dict[str, np.ndarray]:
    """Read each camera's frame; a missing or unreadable image is a one-line error."""
    images = {}
    for camera, path in paths.items():
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise PatriotError(f"{path}: missing or unreadable image (camera {camera})")
        images[camera] = image
    return images


def person_lifecycle(pipeline: Pipeline | None) -> Lifecycle:
    """The birth and death rule of ``pipeline``'s person tracks: :data:`DETECTED_PERSON_LIFECYCLE`
    where its person boxes come from the people detector (its detector stage has one), else
    :data:`PERSON_LIFECYCLE`."""
    detector = getattr(pipeline, "detector", None)
    if getattr(detector, "people", None) is not None:
        return DETECTED_PERSON_LIFECYCLE
    return PERSON_LIFECYCLE


def default_tracker(pipeline: Pipeline | None = None) -> DeckTracker:
    """The tracker every run uses unless given one: assets present when the run starts are
    confirmed at once (as ByteTrack does on its first frame), and tracks are born from pose
    confidence 0.3 (the keypoint pipelines' pose confidence is the mean heatmap peak, which stays
    under 0.5 for weakly trained networks). People are born and confirmed by rules of their own
    (:func:`person_lifecycle` of ``pipeline``: a shadow or a deck marking starts no track), so the
    crew on deck at the start are reported from their second hit where two cameras see them well,
    else from their fourth. People and vehicles are followed by position (their poses come
    without a heading) and a person's track reports the role its jersey readings elect
    (:class:`patriot.tracking.roles.CrewTracker`)."""
    config = TrackerConfig(confirm_at_start=True, high_confidence=0.3)
    config.lifecycles = {**config.lifecycles, "person": person_lifecycle(pipeline)}
    return CrewTracker(config)


@dataclass
class StepResult:
    """One processed time step: the tracked record, the pipeline's estimate behind it and the stage
    timings (seconds: ``total``, ``read_images``, ``tracking`` and the pipeline's own stages)."""

    tracked: PosesRecord
    estimate: FrameEstimate
    timing: dict[str, float]


def process_step(
    frame_set: FrameSet,
    cameras: dict[str, Camera],
    pipeline: Pipeline,
    tracker: DeckTracker,
    images: dict[str, np.ndarray] | None = None,
) -> StepResult:
    """Run ``pipeline`` on one time step and advance ``tracker`` to it. ``images`` (camera →
    (H, W, 3) uint8 BGR) default to the frame set's decoded images, else are read from its paths."""
    start = time.perf_counter()
    if pipeline.needs_images and images is None:
        images = frame_set.images if frame_set.images is not None else load_images(frame_set.image_paths)
    loaded = time.perf_counter()
    # a top-down pipeline may crop where the tracker expects an aircraft (track_hints.py)
    hints = (
        {"hints": tracker.predictions(frame_set.t)} if getattr(pipeline, "uses_track_hints", False) else {}
    )
    estimate: FrameEstimate = pipeline.process(frame_set, cameras, images, **hints)
    processed = time.perf_counter()
    for index, pose in enumerate(estimate.poses):
        pose.id = pose.id or f"D{index}"
    tracked = tracker.update(estimate.t, estimate.poses, estimate.unsolved)
    done = time.perf_counter()
    # total: the stages' own clocks where the pipeline has them (a detector stage that reused
    # another pipeline's detections of the same images reports what they cost), else the wall
    stages = estimate.stage_seconds
    total = sum(stages.values()) + (done - processed) if stages else done - loaded
    timing = {"total": total, "read_images": loaded - start, "tracking": done - processed}
    timing.update(stages)
    return StepResult(PosesRecord(estimate.frame, estimate.t, None, tracked), estimate, timing)


def run_pipeline(
    dataset: RenderedDataset | VideoSource,
    pipeline: Pipeline,
    *,
    tracker: DeckTracker | None = None,
    on_record: Callable[[PosesRecord], None] | None = None,
    progress: bool = True,
) -> RunResult:
    """Process every time step of ``dataset`` in order; ``on_record`` gets each tracked record."""
    tracker = tracker or default_tracker(pipeline)
    cameras = dataset.camera_by_name
    result = RunResult(pipeline.name)
    frames = tqdm(
        dataset.frames(),
        desc=f"track [{pipeline.name}]",
        unit="frame",
        total=len(dataset),
        disable=not progress,
    )
    for frame_set in frames:
        step = process_step(frame_set, cameras, pipeline, tracker)
        estimate = step.estimate
        result.tracked.append(step.tracked)
        result.fused.append(PosesRecord(estimate.frame, estimate.t, None, estimate.poses))
        result.keypoints[estimate.frame] = estimate.keypoints
        result.timings.append(step.timing)
        result.counts.append(dict(estimate.stage_counts))
        if on_record is not None:
            on_record(step.tracked)
    return result
