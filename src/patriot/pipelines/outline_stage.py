"""The outline stage of an image pipeline's time step: the refiner over the step's fused poses
(:mod:`patriot.pipelines.outline`), then, where a track is unsure of its type, its rival types'
outlines (:mod:`patriot.pipelines.outline_types`), with the stage's time and counts."""

from __future__ import annotations

import time

import numpy as np

from patriot.geometry.camera import Camera
from patriot.pipelines.outline import OutlineRefiner
from patriot.pipelines.outline_types import compare_outline_types
from patriot.records import DeckPose


def refine_estimate_poses(
    refiner: OutlineRefiner | None,
    poses: list[DeckPose],
    images: dict[str, np.ndarray] | None,
    cameras: dict[str, Camera],
    stage_seconds: dict[str, float],
    priors: list[DeckPose] | None = None,
    stage_counts: dict[str, int] | None = None,
) -> list[DeckPose]:
    """``refiner`` applied to a time step's fused poses (with the tracker's ``priors``), its time in
    ``stage_seconds["outline"]`` and, with ``stage_counts``, its work there: ``outline_fits`` (fits
    run), ``outline_cut`` and ``outline_unrefined`` (aircraft whose search the budget stopped
    after some fits, or before any: :class:`OutlineWork`), ``outline_unexplained`` (aircraft
    poses not searched: :meth:`OutlineRefiner.answers_to_nothing`), ``outline_held`` (tracked
    aircraft held to their narrow fits: :mod:`patriot.pipelines.outline_search_memory`),
    ``outline_type_fits`` (the rival types'
    fits, with the comparison on: :mod:`patriot.pipelines.outline_types`); the poses unchanged without a refiner or images."""
    if refiner is None or images is None:
        return poses
    result = refiner.refine(poses, images, cameras, priors)
    began = time.perf_counter()
    refined, type_fits = compare_outline_types(refiner, poses, result, images, cameras, priors)
    stage_seconds["outline"] = result.work.seconds + (time.perf_counter() - began)
    if stage_counts is not None:
        stage_counts["outline_fits"] = result.work.fits
        stage_counts["outline_cut"] = result.work.cut
        stage_counts["outline_unrefined"] = result.work.unrefined
        stage_counts["outline_unexplained"] = result.work.unexplained
        stage_counts["outline_held"] = result.work.held
        if refiner.config.types.enabled:
            stage_counts["outline_type_fits"] = type_fits
    return refined
