"""Scoring pipelines against the renderer's ground truth (SPEC 5) and writing the report.

- :mod:`~patriot.evaluation.matching`: per-frame Hungarian matching of estimates to truth.
- :mod:`~patriot.evaluation.pose_metrics`: in-spec %, distance/angle error percentiles, timings,
  false positives, per asset and per pipeline.
- :mod:`~patriot.evaluation.keypoint_metrics`: keypoint pixel error per keypoint name.
- :mod:`~patriot.evaluation.coco_truth`: observability masks and truth keypoints from COCO files.
- :mod:`~patriot.evaluation.report`: ``report.md``, ``metrics.json`` and plots; the terminal table.
- :mod:`~patriot.evaluation.paper`: the published prototype's numbers, for comparison.
"""

from __future__ import annotations

from patriot.evaluation.matching import match_frame
from patriot.evaluation.pose_metrics import (
    AssetMetrics,
    AssetSeries,
    FrameTiming,
    PipelineResult,
    evaluate_poses,
)

__all__ = [
    "AssetMetrics",
    "AssetSeries",
    "FrameTiming",
    "PipelineResult",
    "evaluate_poses",
    "match_frame",
]
