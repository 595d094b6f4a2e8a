"""Keypoints from several cameras → one deck pose per aircraft (shared by every keypoint pipeline).

1. Each camera's keypoint set is solved alone (the chosen solver), trying the wings-spread and the
   wings-folded model and keeping the one with the lower reprojection error.
2. The single-camera poses are grouped across cameras on the deck plane
   (:func:`patriot.tracking.fusion.cluster_camera_poses`).
3. ``deck`` solver: one joint deck-constrained solve over all keypoints of a group, seeded with the
   group's fused pose. ``pnp-svd``: the paper's per-camera poses fused by their covariances.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from patriot.assets import AircraftModel, load_aircraft
from patriot.data.rendered import FrameSet
from patriot.geometry.camera import Camera
from patriot.geometry.deck_pose import solve_deck_pose
from patriot.geometry.pnp_svd import solve_pnp_svd
from patriot.geometry.pose import KeypointObservation, PoseSolution
from patriot.pipelines.base import FrameEstimate
from patriot.records import DeckPose, Keypoints
from patriot.tracking.fusion import cluster_camera_poses, fuse_cluster

SOLVERS = ("deck", "pnp-svd")


@dataclass
class CameraSolution:
    keypoints: Keypoints
    solution: PoseSolution
    wings: str


def _observation(keypoints: Keypoints, camera: Camera) -> KeypointObservation:
    pixels = np.where(keypoints.confidence[:, None] > 0, keypoints.xy, np.nan)
    return KeypointObservation(camera=camera, pixels=pixels, weights=keypoints.confidence.copy())


def _score(solution: PoseSolution) -> tuple[int, float]:
    return (-solution.n_inliers, round(float(solution.rms_px), 6))


def _solve_one(
    observations: list[KeypointObservation],
    model: AircraftModel,
    solver: str,
    init: tuple[float, float, float] | None = None,
) -> tuple[PoseSolution, str] | None:
    best: tuple[PoseSolution, str] | None = None
    for wings in ("spread", "folded"):
        points = model.points(wings)
        if solver == "pnp-svd" and len(observations) == 1:
            solution = solve_pnp_svd(observations[0], points)
        else:
            solution = solve_deck_pose(observations, points, init=init)
        # More inliers first (the wrong wing model turns the wingtips into rejected outliers, with
        # a small RMS over what is left), then the lower RMS.
        if solution.success and (best is None or _score(solution) < _score(best[0])):
            best = (solution, wings)
    return best


def _to_pose(solution: PoseSolution, class_name: str, wings: str, confidence: float, **extra) -> DeckPose:
    return DeckPose(
        id="",
        class_name=class_name,
        x=solution.x,
        y=solution.y,
        yaw_deg=math.degrees(solution.yaw),
        confidence=confidence,
        covariance=solution.covariance,
        extra={"wings": wings, "rms_px": round(float(solution.rms_px), 3), **extra},
    )


def solve_keypoint_sets(
    keypoint_sets: list[Keypoints], cameras: dict[str, Camera], solver: str = "deck", gate_m: float = 3.0
) -> tuple[list[DeckPose], list[DeckPose]]:
    """Per-camera keypoint sets → (fused poses, one per aircraft; per-camera poses).

    keypoint_sets: each with ``xy`` (17, 2) px and ``confidence`` (17,) (0 = not found).
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    singles: list[CameraSolution] = []
    camera_poses: list[DeckPose] = []
    for keypoints in keypoint_sets:
        model = load_aircraft(keypoints.class_name)
        found = _solve_one([_observation(keypoints, cameras[keypoints.camera])], model, solver)
        if found is None:
            continue
        solution, wings = found
        singles.append(CameraSolution(keypoints, solution, wings))
        confidence = float(np.mean(keypoints.confidence[keypoints.confidence > 0]))
        camera_poses.append(
            _to_pose(solution, keypoints.class_name, wings, confidence, camera=keypoints.camera)
        )
    fused: list[DeckPose] = []
    for cluster in cluster_camera_poses(camera_poses, gate_m=gate_m):
        members = [camera_poses[i] for i in cluster]
        combined = fuse_cluster(members)
        wings = [m.extra["wings"] for m in members]
        combined.extra["wings"] = max(set(wings), key=wings.count)
        if solver == "deck" and len(cluster) > 1:
            model = load_aircraft(combined.class_name)
            observations = [
                _observation(singles[i].keypoints, cameras[singles[i].keypoints.camera]) for i in cluster
            ]
            init = (combined.x, combined.y, math.radians(combined.yaw_deg or 0.0))
            found = _solve_one(observations, model, solver, init=init)
            if found is not None:
                solution, wings = found
                combined = _to_pose(
                    solution,
                    combined.class_name,
                    wings,
                    combined.confidence,
                    cameras=[m.extra["camera"] for m in members],
                )
        fused.append(combined)
    return fused, camera_poses


def estimate_from_keypoints(
    frame_set: FrameSet,
    cameras: dict[str, Camera],
    keypoint_sets: list[Keypoints],
    solver: str,
    stage_seconds: dict[str, float],
) -> FrameEstimate:
    """A keypoint pipeline's time step: solve the keypoint sets, time it, and wrap it all up."""
    start = time.perf_counter()
    poses, camera_poses = solve_keypoint_sets(keypoint_sets, cameras, solver)
    stage_seconds["solver+fusion"] = time.perf_counter() - start
    return FrameEstimate(
        frame=frame_set.frame,
        t=frame_set.t,
        poses=poses,
        camera_poses=camera_poses,
        keypoints=keypoint_sets,
        stage_seconds=stage_seconds,
    )
