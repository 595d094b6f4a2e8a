"""Tracking metrics on the deck plane (py-motmetrics) from lists of poses records."""

from __future__ import annotations

import json

import numpy as np
import pytest

from patriot.records import DeckPose, PosesRecord
from patriot.tracking.metrics import HEADLINE_KEYS, headline, tracking_metrics


def record(frame: int, assets: list[tuple[str, float, float]], cls: str = "fa18") -> PosesRecord:
    return PosesRecord(frame, frame / 10.0, None, [DeckPose(i, cls, x, y, 0.0) for i, x, y in assets])


def scene(n_frames: int = 20) -> list[PosesRecord]:
    return [record(f, [("AC101", 100.0 + f, 0.0), ("AC102", 100.0 + f, 10.0)]) for f in range(n_frames)]


def test_perfect_tracking_scores_one():
    truth = scene()
    estimate = [
        record(
            r.frame,
            [("T001", a.x + 0.3, a.y) if a.id == "AC101" else ("T002", a.x, a.y - 0.4) for a in r.assets],
        )
        for r in truth
    ]
    report = tracking_metrics(truth, estimate, gate_m=1.0)
    assert report["mota"] == pytest.approx(1.0) and report["idf1"] == pytest.approx(1.0)
    assert report["id_switches"] == 0 and report["false_positives"] == 0 and report["misses"] == 0
    assert report["num_frames"] == 20 and report["num_objects"] == 40
    assert report["motp_m"] == pytest.approx(0.35)
    assert json.loads(json.dumps(report)) == report  # plain data, ready for metrics.json
    assert list(headline(report)) == list(HEADLINE_KEYS) and headline(report)["mota"] == report["mota"]
    assert report["per_asset"]["AC101"] == {
        "frames": 20, "tracked_frames": 20, "tracked_fraction": 1.0,
        "id_switches": 0, "fragmentations": 0, "track_ids": ["T001"],
    }  # fmt: skip


def test_an_id_swap_counts_two_switches():
    truth = scene()
    estimate = []
    for r in truth:
        swapped = r.frame >= 10
        names = {"AC101": "T002" if swapped else "T001", "AC102": "T001" if swapped else "T002"}
        estimate.append(record(r.frame, [(names[a.id], a.x, a.y) for a in r.assets]))
    report = tracking_metrics(truth, estimate)
    assert report["id_switches"] == 2
    assert report["mota"] == pytest.approx(1.0 - 2 / 40)
    assert report["idf1"] == pytest.approx(0.5)  # each truth id keeps one track id for half the frames
    assert report["per_asset"]["AC101"]["id_switches"] == 1
    assert report["per_asset"]["AC101"]["track_ids"] in (["T001", "T002"], ["T002", "T001"])


def test_gate_misses_gaps_and_fragmentation():
    truth = scene()
    estimate = []
    for r in truth:
        assets = []
        for a in r.assets:
            if a.id == "AC101" and r.frame in (5, 6, 12):
                continue  # two gaps: fragmentations
            offset = 1.5 if (a.id == "AC102" and r.frame == 3) else 0.0  # outside the 1 m gate
            assets.append(("T001" if a.id == "AC101" else "T002", a.x + offset, a.y))
        estimate.append(record(r.frame, assets))
    estimate = [e for e in estimate if e.frame != 15]  # a frame the tracker never wrote
    report = tracking_metrics(truth, estimate, gate_m=1.0)
    misses = 3 + 1 + 2  # AC101 gaps, AC102 out of gate, frame 15 both
    assert report["misses"] == misses and report["false_positives"] == 1
    assert report["mota"] == pytest.approx(1 - (misses + 1) / 40)
    assert report["per_asset"]["AC101"]["fragmentations"] == 3  # frames 5-6, 12, 15
    assert report["per_asset"]["AC102"]["fragmentations"] == 2  # frames 3, 15
    assert report["fragmentations"] == 5  # motmetrics' own count agrees with the per-asset split
    assert report["per_asset"]["AC101"]["tracked_frames"] == 16
    # a wider gate takes the 1.5 m estimate
    assert tracking_metrics(truth, estimate, gate_m=2.0)["false_positives"] == 0


def test_classes_must_agree_and_empty_input_is_defined():
    truth = [record(0, [("P1", 50.0, 0.0)], cls="person")]
    estimate = [record(0, [("T001", 50.0, 0.0)], cls="fa18")]
    report = tracking_metrics(truth, estimate)
    assert report["misses"] == 1 and report["false_positives"] == 1
    empty = tracking_metrics([], [])
    assert empty["mota"] is None and empty["per_asset"] == {}
    with pytest.raises(ValueError):
        tracking_metrics(truth, estimate, gate_m=0.0)
    assert np.isfinite(report["mota"])
