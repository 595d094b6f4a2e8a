"""Keypoint pixel error per keypoint name, against the truth keypoints (reported beside the
pose errors, since yaw within 0.5° needs keypoints to about half a pixel).

Instances are given as ``(frame, Keypoints)`` pairs. A truth keypoint counts where its confidence is
> 0 (build truth with confidence 1 for visible keypoints, COCO v = 2, and 0 otherwise:
:func:`patriot.evaluation.coco_truth.truth_keypoints_from_coco` does that); an estimated keypoint
counts where its confidence is > 0. In each (frame, camera, class) the estimated instances are
matched to the truth instances by :func:`~patriot.evaluation.matching.gated_assignment` on the
median pixel distance over the keypoints valid in both, divided by the truth instance's size (the
diagonal of its box, or of its valid keypoints' extent when larger or when it has no box); pairs
above ``gate`` are not matched. Asset ids play
no part, so detector-indexed estimates are scored like the oracle's.

The error of a keypoint is its pixel distance to the truth keypoint, over matched instances where
both are valid; a truth-valid keypoint that the matched estimate lacks is "missed". Median and 95th
percentile are NumPy's (linear interpolation).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from typing import Any

import numpy as np

from patriot.evaluation.matching import gated_assignment
from patriot.records import Keypoints


def _instance_cost(truth: Keypoints, estimate: Keypoints) -> float:
    both = (truth.confidence > 0) & (estimate.confidence > 0)
    if len(truth.xy) != len(estimate.xy) or not both.any():
        return float("inf")
    valid = truth.xy[truth.confidence > 0]
    size = float(np.linalg.norm(valid.max(axis=0) - valid.min(axis=0)))
    if truth.box is not None:
        size = max(size, float(np.hypot(truth.box[2] - truth.box[0], truth.box[3] - truth.box[1])))
    return float(np.median(np.linalg.norm(truth.xy[both] - estimate.xy[both], axis=1))) / max(size, 1.0)


def _stats(errors: np.ndarray, missed: int) -> dict[str, Any]:
    has = errors.size > 0
    return {
        "n": int(errors.size),
        "missed": int(missed),
        "median_px": round(float(np.median(errors)), 4) if has else None,
        "p95_px": round(float(np.percentile(errors, 95)), 4) if has else None,
    }


def keypoint_pixel_errors(
    truth: Sequence[tuple[int, Keypoints]],
    estimates: Sequence[tuple[int, Keypoints]],
    keypoint_names: Sequence[str],
    *,
    gate: float = 0.25,
) -> dict[str, Any]:
    """Per-keypoint pixel errors of one pipeline.

    Returns ``{"keypoints": {name: {"n", "missed", "median_px", "p95_px"}}, "all": {...},
    "instances": {"truth", "estimated", "matched"}}`` — the dict that
    :func:`patriot.evaluation.report.write_report` takes per pipeline as ``keypoint_errors``.
    Instances whose keypoint count differs from ``len(keypoint_names)`` raise ``ValueError``.
    """
    names = list(keypoint_names)
    groups: dict[tuple[int, str, str], tuple[list[Keypoints], list[Keypoints]]] = defaultdict(
        lambda: ([], [])
    )
    for side, pairs in ((0, truth), (1, estimates)):
        for frame, keypoints in pairs:
            if len(keypoints.xy) != len(names):
                raise ValueError(
                    f"keypoints of {keypoints.class_name!r} in {keypoints.camera!r}, frame {frame}: "
                    f"{len(keypoints.xy)} points, expected {len(names)}"
                )
            groups[(int(frame), keypoints.camera, keypoints.class_name)][side].append(keypoints)

    errors: list[list[float]] = [[] for _ in names]
    missed = np.zeros(len(names), dtype=int)
    matched_instances = 0
    for truth_list, estimate_list in groups.values():
        if not truth_list or not estimate_list:
            continue
        cost = np.array([[_instance_cost(t, e) for e in estimate_list] for t in truth_list])
        for i, j in gated_assignment(cost, cost <= gate):
            matched_instances += 1
            t, e = truth_list[i], estimate_list[j]
            truth_valid = t.confidence > 0
            both = truth_valid & (e.confidence > 0)
            distance = np.linalg.norm(t.xy - e.xy, axis=1)
            for k in np.flatnonzero(both):
                errors[k].append(float(distance[k]))
            missed += truth_valid & ~both

    per_name = {name: _stats(np.array(errors[k]), missed[k]) for k, name in enumerate(names)}
    return {
        "keypoints": per_name,
        "all": _stats(np.array([e for column in errors for e in column]), int(missed.sum())),
        "instances": {
            "truth": len(truth),
            "estimated": len(estimates),
            "matched": matched_instances,
        },
    }
