"""Tracking metrics on the deck plane with py-motmetrics: MOTA, IDF1, ID switches, fragmentation.

Per frame, truth assets and estimated tracks of the same class are matched within ``gate_m`` metres
of planar distance (``motmetrics.distances.norm2squared_matrix`` with ``max_d2 = gate_m**2``) by
``motmetrics.MOTAccumulator``, which carries identities across frames (CLEAR-MOT and ID measures).

Example::

    from patriot.io import read_jsonl
    truth = [PosesRecord.from_json(line) for line in read_jsonl("run/truth.jsonl")]
    tracked = [PosesRecord.from_json(line) for line in read_jsonl("run/poses.jsonl")]
    report = tracking_metrics(truth, tracked, gate_m=1.0)
    report["mota"], report["idf1"], report["id_switches"], report["per_asset"]["AC101"]
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import motmetrics
import numpy as np

from patriot.records import PosesRecord

_SUMMARY = {
    "mota": "mota",
    "idf1": "idf1",
    "idp": "idp",
    "idr": "idr",
    "precision": "precision",
    "recall": "recall",
    "id_switches": "num_switches",
    "fragmentations": "num_fragmentations",
    "false_positives": "num_false_positives",
    "misses": "num_misses",
    "matches": "num_matches",
    "num_frames": "num_frames",
    "num_objects": "num_objects",
    "num_unique_objects": "num_unique_objects",
    "mostly_tracked": "mostly_tracked",
    "partially_tracked": "partially_tracked",
    "mostly_lost": "mostly_lost",
}


HEADLINE_KEYS = ("mota", "idf1", "id_switches", "fragmentations", "false_positives", "misses", "motp_m")


def headline(report: dict[str, Any]) -> dict[str, Any]:
    """The scalar headline scores of a :func:`tracking_metrics` report, for a one-row table."""
    return {key: report.get(key) for key in HEADLINE_KEYS}


def _plain(value: Any) -> float | int | None:
    """A JSON-friendly number: ints stay ints, NaN becomes None."""
    if isinstance(value, int | np.integer):
        return int(value)
    value = float(value)
    return None if math.isnan(value) else value


def _fragmentations(types: list[str]) -> int:
    """Tracked → not tracked switches within the tracked span (motmetrics' num_fragmentations)."""
    tracked = [kind != "MISS" for kind in types]
    if not any(tracked):
        return 0
    first, last = tracked.index(True), len(tracked) - 1 - tracked[::-1].index(True)
    span = tracked[first : last + 1]
    return sum(1 for before, now in itertools.pairwise(span) if before and not now)


def tracking_metrics(
    truth_records: list[PosesRecord], estimate_records: list[PosesRecord], gate_m: float = 1.0
) -> dict[str, Any]:
    """Tracking scores of ``estimate_records`` against ``truth_records`` (matched by ``frame``).

    Truth frames without an estimate record count every asset as missed; estimate frames without
    truth are ignored. Returns a plain dict: ``mota``, ``idf1``, ``idp``, ``idr``, ``precision``,
    ``recall`` (fractions; None when undefined), ``id_switches``, ``fragmentations``,
    ``false_positives``, ``misses``, ``matches``, ``num_frames``, ``num_objects``, ``mostly_tracked``,
    ..., ``motp_m`` (mean matched distance, metres), ``gate_m``, and ``per_asset``: for each truth
    id ``{"frames", "tracked_frames", "tracked_fraction", "id_switches", "fragmentations",
    "track_ids"}`` (``track_ids``: estimate ids matched to it, most frames first).
    """
    if not gate_m > 0.0:
        raise ValueError(f"tracking_metrics: gate_m must be > 0, got {gate_m}")
    estimates_by_frame = {record.frame: record for record in estimate_records}
    object_numbers: dict[str, int] = {}
    hypothesis_numbers: dict[str, int] = {}
    accumulator = motmetrics.MOTAccumulator(auto_id=False)  # its ids must be numbers: map them
    for truth in sorted(truth_records, key=lambda record: record.frame):
        estimate = estimates_by_frame.get(truth.frame)
        hypotheses = [] if estimate is None else estimate.assets
        objects = truth.assets
        truth_xy = np.array([[a.x, a.y] for a in objects], dtype=float).reshape(-1, 2)
        estimate_xy = np.array([[h.x, h.y] for h in hypotheses], dtype=float).reshape(-1, 2)
        distances = motmetrics.distances.norm2squared_matrix(truth_xy, estimate_xy, max_d2=gate_m**2)
        distances = np.asarray(distances, dtype=float).reshape(len(objects), len(hypotheses))
        for row, asset in enumerate(objects):
            for col, hypothesis in enumerate(hypotheses):
                if hypothesis.class_name != asset.class_name:
                    distances[row, col] = np.nan
        accumulator.update(
            [object_numbers.setdefault(a.id, len(object_numbers)) for a in objects],
            [hypothesis_numbers.setdefault(h.id, len(hypothesis_numbers)) for h in hypotheses],
            distances,
            frameid=truth.frame,
        )

    report: dict[str, Any] = {"gate_m": float(gate_m)}
    if not object_numbers and not hypothesis_numbers:
        report.update(dict.fromkeys(_SUMMARY))
        report.update(motp_m=None, per_asset={})
        return report
    host = motmetrics.metrics.create()
    summary = host.compute(accumulator, metrics=sorted(set(_SUMMARY.values())), name="all")
    for key, column in _SUMMARY.items():
        report[key] = _plain(summary[column].iloc[0])

    events = accumulator.mot_events
    matched = events[events.Type.isin(["MATCH", "SWITCH"])]
    report["motp_m"] = _plain(np.sqrt(matched.D.to_numpy(dtype=float)).mean()) if len(matched) else None
    object_names = {number: name for name, number in object_numbers.items()}
    hypothesis_names = {number: name for name, number in hypothesis_numbers.items()}
    per_asset: dict[str, dict[str, Any]] = {}
    for number, name in object_names.items():
        mine = events[(events.OId == number) & events.Type.isin(["MATCH", "SWITCH", "MISS"])]
        types = mine.Type.tolist()
        tracked = mine[mine.Type != "MISS"]
        counts = tracked.HId.value_counts()
        per_asset[name] = {
            "frames": len(types),
            "tracked_frames": len(tracked),
            "tracked_fraction": len(tracked) / len(types) if types else None,
            "id_switches": int((mine.Type == "SWITCH").sum()),
            "fragmentations": _fragmentations(types),
            "track_ids": [hypothesis_names[int(h)] for h in counts.index],
        }
    report["per_asset"] = per_asset
    return report
