"""Pose metrics of one pipeline against ground truth (SPEC 5).

Per frame, estimates are matched to truth with :func:`~patriot.evaluation.matching.match_frame`
(Hungarian on planar distance, 5 m gate, same class). For each truth asset and frame:

- distance error: planar distance of the reference points, metres;
- yaw error: estimate − truth wrapped to (-180, 180], degrees; the angle error is its magnitude;
- **in spec** when matched with distance ≤ ``spec_m`` and, for classes whose heading is scored,
  angle ≤ ``spec_deg``. A missed asset is out of spec.

Heading rule (a decision, documented here and in the report): heading is scored for the aircraft
classes (the types with a keypoint file, :func:`patriot.assets.aircraft_classes`). For them an
estimate without a yaw (``yaw_deg`` None) is out of spec. People and support equipment are in spec
on distance alone; their yaw error is still reported when both sides have one. A truth pose without
a yaw is scored on distance alone.

Percentiles are NumPy's (linear interpolation) over the matched frames; the angle percentiles over
the matched frames that have an angle error. Unmatched estimates are false positives, counted per
class and reported per frame of truth.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from patriot.errors import PatriotError
from patriot.evaluation.matching import match_frame
from patriot.records import PosesRecord, wrap_deg


@dataclass
class FrameTiming:
    """Wall time a pipeline spent on one frame (time step): ``seconds`` in total, ``stages`` by
    stage name (``"detector"``, ``"keypoints"``, ``"solver"``, ...), also in seconds."""

    frame: int
    seconds: float
    stages: dict[str, float] = field(default_factory=dict)


def _percentile(values: np.ndarray, q: float) -> float | None:
    values = values[np.isfinite(values)]
    return float(np.percentile(values, q)) if values.size else None


def _json_number(value: float | None, digits: int = 6) -> float | None:
    if value is None or not np.isfinite(value):
        return None
    return round(float(value), digits)


def _json_series(values: np.ndarray, digits: int = 6) -> list[Any]:
    return [_json_number(v, digits) for v in np.asarray(values, dtype=float)]


@dataclass
class AssetSeries:
    """One truth asset's per-frame errors, all arrays (n,) over the frames it is in the truth.

    frames: frame numbers; t: seconds; matched: an estimate was matched; distance_m: planar error
    in metres (NaN when missed); yaw_error_deg: signed, wrapped estimate − truth in degrees (NaN when
    missed or undefined); in_spec: bool; observable: bool, or None when no mask was given.
    """

    asset_id: str
    class_name: str
    heading_scored: bool
    frames: np.ndarray
    t: np.ndarray
    matched: np.ndarray
    distance_m: np.ndarray
    yaw_error_deg: np.ndarray
    in_spec: np.ndarray
    observable: np.ndarray | None = None

    @property
    def angle_error_deg(self) -> np.ndarray:
        """(n,) absolute yaw error in degrees, NaN where undefined."""
        return np.abs(self.yaw_error_deg)

    def to_json(self) -> dict[str, Any]:
        return {
            "asset_id": self.asset_id,
            "class": self.class_name,
            "heading_scored": self.heading_scored,
            "frame": [int(f) for f in self.frames],
            "t": _json_series(self.t),
            "matched": [bool(m) for m in self.matched],
            "distance_m": _json_series(self.distance_m),
            "yaw_error_deg": _json_series(self.yaw_error_deg),
            "in_spec": [bool(s) for s in self.in_spec],
            "observable": None if self.observable is None else [bool(o) for o in self.observable],
        }


@dataclass
class TimingStats:
    """Time per frame in milliseconds: median and 95th percentile, overall and per stage."""

    frames: int
    median_ms: float | None
    p95_ms: float | None
    stages_median_ms: dict[str, float | None] = field(default_factory=dict)
    stages_p95_ms: dict[str, float | None] = field(default_factory=dict)

    @classmethod
    def from_timings(cls, timings: Sequence[FrameTiming]) -> TimingStats:
        total_ms = np.array([t.seconds * 1000.0 for t in timings], dtype=float)
        stage_names = sorted({name for t in timings for name in t.stages})
        stage_ms = {
            name: np.array([t.stages[name] * 1000.0 for t in timings if name in t.stages])
            for name in stage_names
        }
        return cls(
            frames=len(timings),
            median_ms=_percentile(total_ms, 50),
            p95_ms=_percentile(total_ms, 95),
            stages_median_ms={n: _percentile(v, 50) for n, v in stage_ms.items()},
            stages_p95_ms={n: _percentile(v, 95) for n, v in stage_ms.items()},
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "median_ms": _json_number(self.median_ms, 3),
            "p95_ms": _json_number(self.p95_ms, 3),
            "stages_median_ms": {k: _json_number(v, 3) for k, v in self.stages_median_ms.items()},
            "stages_p95_ms": {k: _json_number(v, 3) for k, v in self.stages_p95_ms.items()},
        }


@dataclass
class AssetMetrics:
    """The report row of one asset (or of all assets pooled, ``asset_id == "all"``).

    Percentages are 0–100; distances in metres, angles in degrees, times in milliseconds (the
    pipeline's per-frame time, the same for each of its assets). ``None`` where nothing was measured
    (no matched frame, no observability mask, no timings). ``false_positives_per_frame`` counts the
    unmatched estimates of the asset's class (all classes for the pooled row) per truth frame.
    """

    asset_id: str
    class_name: str
    heading_scored: bool
    frames: int
    matched_frames: int
    in_spec_frames: int
    in_spec_pct: float
    observable_frames: int | None
    in_spec_observable_pct: float | None
    distance_median_m: float | None
    distance_p95_m: float | None
    angle_median_deg: float | None
    angle_p95_deg: float | None
    time_median_ms: float | None
    time_p95_ms: float | None
    false_positives_per_frame: float

    def to_json(self) -> dict[str, Any]:
        record: dict[str, Any] = {}
        for name, value in self.__dict__.items():
            key = "class" if name == "class_name" else name
            record[key] = _json_number(value) if isinstance(value, float) else value
        return record


@dataclass
class PipelineResult:
    """Everything measured for one pipeline: per-asset rows, the pooled row, the per-frame series.

    ``assets`` and ``series`` are keyed by truth asset id, in order of first appearance.
    ``false_positives`` is (n_frames,) unmatched estimates per truth frame (``frames`` their numbers).
    """

    assets: dict[str, AssetMetrics]
    overall: AssetMetrics
    series: dict[str, AssetSeries]
    frames: np.ndarray
    false_positives: np.ndarray
    false_positives_by_class: dict[str, int]
    timing: TimingStats | None
    settings: dict[str, Any]

    def yaw_errors_deg(self, heading_scored_only: bool = True) -> np.ndarray:
        """(m,) signed yaw errors in degrees of every matched asset-frame that has one."""
        values = [
            s.yaw_error_deg for s in self.series.values() if s.heading_scored or not heading_scored_only
        ]
        pooled = np.concatenate(values) if values else np.zeros(0)
        return pooled[np.isfinite(pooled)]

    def to_json(self, include_series: bool = True) -> dict[str, Any]:
        record: dict[str, Any] = {
            "settings": self.settings,
            "frames": len(self.frames),
            "overall": self.overall.to_json(),
            "assets": {k: v.to_json() for k, v in self.assets.items()},
            "false_positives_total": int(self.false_positives.sum()),
            "false_positives_by_class": dict(self.false_positives_by_class),
            "timing": None if self.timing is None else self.timing.to_json(),
        }
        if include_series:
            record["series"] = {k: v.to_json() for k, v in self.series.items()}
            record["false_positives_per_frame_series"] = {
                "frame": [int(f) for f in self.frames],
                "false_positives": [int(n) for n in self.false_positives],
            }
        return record


def _index_by_frame(records: Sequence[PosesRecord], where: str) -> dict[int, PosesRecord]:
    by_frame: dict[int, PosesRecord] = {}
    for record in records:
        if record.frame in by_frame:
            raise PatriotError(
                f"{where}: frame {record.frame} appears twice (evaluate fused output, one line per frame)"
            )
        by_frame[record.frame] = record
    return by_frame


class _SeriesBuilder:
    """Collects one asset's per-frame values while the frames are scored."""

    def __init__(self, asset_id: str, class_name: str, heading_scored: bool) -> None:
        self.asset_id, self.class_name, self.heading_scored = asset_id, class_name, heading_scored
        self.rows: list[tuple[int, float, bool, float, float, bool, bool]] = []

    def build(self, with_observable: bool) -> AssetSeries:
        columns: list[Any] = list(zip(*self.rows, strict=True)) if self.rows else [()] * 7
        return AssetSeries(
            asset_id=self.asset_id,
            class_name=self.class_name,
            heading_scored=self.heading_scored,
            frames=np.array(columns[0], dtype=int),
            t=np.array(columns[1], dtype=float),
            matched=np.array(columns[2], dtype=bool),
            distance_m=np.array(columns[3], dtype=float),
            yaw_error_deg=np.array(columns[4], dtype=float),
            in_spec=np.array(columns[5], dtype=bool),
            observable=np.array(columns[6], dtype=bool) if with_observable else None,
        )


def _metrics_row(
    asset_id: str,
    class_name: str,
    heading_scored: bool,
    series: Sequence[AssetSeries],
    timing: TimingStats | None,
    false_positives_per_frame: float,
) -> AssetMetrics:
    matched = np.concatenate([s.matched for s in series])
    in_spec = np.concatenate([s.in_spec for s in series])
    distance = np.concatenate([s.distance_m for s in series])
    # The pooled angle statistics are over the assets whose heading is scored, when there are any.
    angle_series = [s for s in series if s.heading_scored] or list(series)
    angle = np.concatenate([s.angle_error_deg for s in angle_series])
    observable_frames: int | None = None
    in_spec_observable_pct: float | None = None
    if all(s.observable is not None for s in series):
        observable = np.concatenate([s.observable for s in series])  # type: ignore[misc]
        observable_frames = int(observable.sum())
        if observable_frames:
            in_spec_observable_pct = 100.0 * float(in_spec[observable].mean())
    return AssetMetrics(
        asset_id=asset_id,
        class_name=class_name,
        heading_scored=heading_scored,
        frames=len(in_spec),
        matched_frames=int(matched.sum()),
        in_spec_frames=int(in_spec.sum()),
        in_spec_pct=100.0 * float(in_spec.mean()) if len(in_spec) else 0.0,
        observable_frames=observable_frames,
        in_spec_observable_pct=in_spec_observable_pct,
        distance_median_m=_percentile(distance, 50),
        distance_p95_m=_percentile(distance, 95),
        angle_median_deg=_percentile(angle, 50),
        angle_p95_deg=_percentile(angle, 95),
        time_median_ms=None if timing is None else timing.median_ms,
        time_p95_ms=None if timing is None else timing.p95_ms,
        false_positives_per_frame=false_positives_per_frame,
    )


def evaluate_poses(
    truth: Sequence[PosesRecord],
    estimates: Sequence[PosesRecord],
    *,
    timings: Sequence[FrameTiming] | None = None,
    observable: dict[tuple[int, str], bool] | None = None,
    gate_m: float = 5.0,
    spec_m: float = 1.0,
    spec_deg: float = 0.5,
    heading_classes: Collection[str] | None = None,
) -> PipelineResult:
    """Score one pipeline's poses against the truth, frame by frame.

    ``truth`` and ``estimates`` hold one record per frame (SPEC 3 poses lines); a truth frame with
    no estimate record counts every asset in it as missed, an estimate frame without truth is an
    error. ``observable`` maps (frame, truth asset id) to whether the asset could be seen (e.g. ≥ 6
    visible keypoints in some camera); a key not in it counts as not observable. ``heading_classes``
    are the classes whose yaw is scored (default: the aircraft classes).
    """
    if heading_classes is None:
        from patriot.assets import aircraft_classes

        heading_classes = aircraft_classes()
    heading_classes = set(heading_classes)
    truth_by_frame = _index_by_frame(truth, "truth")
    estimates_by_frame = _index_by_frame(estimates, "estimates")
    extra = sorted(set(estimates_by_frame) - set(truth_by_frame))
    if extra:
        raise PatriotError(f"estimates: frame {extra[0]} has no ground truth ({len(extra)} such frames)")

    builders: dict[str, _SeriesBuilder] = {}
    frames = np.array(sorted(truth_by_frame), dtype=int)
    false_positives = np.zeros(len(frames), dtype=int)
    false_positives_by_class: dict[str, int] = {}
    for frame_index, frame in enumerate(frames):
        truth_record = truth_by_frame[int(frame)]
        estimate_poses = estimates_by_frame[frame].assets if frame in estimates_by_frame else []
        seen_ids: set[str] = set()
        for pose in truth_record.assets:
            if pose.id in seen_ids:
                raise PatriotError(f"truth: frame {frame}: asset id {pose.id!r} appears twice")
            seen_ids.add(pose.id)
        pairs = dict(match_frame(truth_record.assets, estimate_poses, gate_m))
        for estimate_index in sorted(set(range(len(estimate_poses))) - set(pairs.values())):
            class_name = estimate_poses[estimate_index].class_name
            false_positives_by_class[class_name] = false_positives_by_class.get(class_name, 0) + 1
            false_positives[frame_index] += 1
        for truth_index, pose in enumerate(truth_record.assets):
            heading_class = pose.class_name in heading_classes
            builder = builders.setdefault(pose.id, _SeriesBuilder(pose.id, pose.class_name, heading_class))
            heading_scored = heading_class and pose.yaw_deg is not None
            distance = yaw_error = float("nan")
            in_spec = False
            if truth_index in pairs:
                estimate = estimate_poses[pairs[truth_index]]
                distance = float(np.hypot(estimate.x - pose.x, estimate.y - pose.y))
                if estimate.yaw_deg is not None and pose.yaw_deg is not None:
                    yaw_error = wrap_deg(estimate.yaw_deg - pose.yaw_deg)
                heading_ok = abs(yaw_error) <= spec_deg if heading_scored else True
                in_spec = distance <= spec_m and heading_ok
            is_observable = bool(observable.get((int(frame), pose.id), False)) if observable else False
            builder.rows.append(
                (
                    int(frame),
                    truth_record.t,
                    truth_index in pairs,
                    distance,
                    yaw_error,
                    in_spec,
                    is_observable,
                )
            )

    with_observable = observable is not None
    series = {asset_id: b.build(with_observable) for asset_id, b in builders.items()}
    timing = TimingStats.from_timings(timings) if timings else None
    n_frames = max(len(frames), 1)
    assets = {
        asset_id: _metrics_row(
            asset_id,
            s.class_name,
            s.heading_scored,
            [s],
            timing,
            false_positives_by_class.get(s.class_name, 0) / n_frames,
        )
        for asset_id, s in series.items()
    }
    classes = {s.class_name for s in series.values()}
    overall = _metrics_row(
        "all",
        classes.pop() if len(classes) == 1 else "all",
        any(s.heading_scored for s in series.values()),
        list(series.values()) or [_SeriesBuilder("all", "all", False).build(with_observable)],
        timing,
        float(false_positives.sum()) / n_frames,
    )
    return PipelineResult(
        assets=assets,
        overall=overall,
        series=series,
        frames=frames,
        false_positives=false_positives,
        false_positives_by_class=false_positives_by_class,
        timing=timing,
        settings={
            "gate_m": gate_m,
            "spec_m": spec_m,
            "spec_deg": spec_deg,
            "heading_classes": sorted(heading_classes),
            "observable_mask": with_observable,
        },
    )
