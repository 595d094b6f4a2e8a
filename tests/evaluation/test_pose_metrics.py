"""Pose metrics on hand-built truth/estimate series whose answers are known by construction."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from patriot.errors import PatriotError
from patriot.evaluation import FrameTiming, evaluate_poses
from patriot.records import DeckPose, PosesRecord


def offset_pose(truth: DeckPose, distance: float, yaw_error: float | None, rng, new_id="e") -> DeckPose:
    """An estimate ``distance`` metres from ``truth`` in a random direction, yaw off by ``yaw_error``."""
    direction = rng.uniform(0, 2 * math.pi)
    yaw = None if yaw_error is None else truth.yaw_deg + yaw_error
    return DeckPose(
        new_id,
        truth.class_name,
        truth.x + distance * math.cos(direction),
        truth.y + distance * math.sin(direction),
        yaw,
    )


def series(n_frames: int, *assets: DeckPose) -> list[PosesRecord]:
    return [
        PosesRecord(f, f / 10, None, [DeckPose(a.id, a.class_name, a.x + f, a.y, a.yaw_deg) for a in assets])
        for f in range(n_frames)
    ]


def test_exactly_k_frames_in_spec_misses_and_both_spec_limits(rng):
    truth = series(20, DeckPose("AC101", "fa18", 100, 0, 170.0))
    # Per frame: in spec (0.9 m, ±0.45°), out by distance (1.1 m), out by angle (0.55°), missed.
    plan = ["in"] * 11 + ["far"] * 3 + ["turned"] * 2 + ["missed"] * 4
    rng.shuffle(plan)
    estimates = []
    for record, kind in zip(truth, plan, strict=True):
        pose = record.assets[0]
        error = {"in": (0.9, 0.45 * rng.choice([-1, 1])), "far": (1.1, 0.1), "turned": (0.2, 0.55)}.get(kind)
        assets = [] if error is None else [offset_pose(pose, *error, rng)]
        estimates.append(PosesRecord(record.frame, record.t, None, assets))
    result = evaluate_poses(truth, estimates)
    row = result.assets["AC101"]
    assert row.in_spec_frames == 11 and row.in_spec_pct == pytest.approx(55.0)
    assert row.matched_frames == 16 and row.frames == 20
    assert list(result.series["AC101"].in_spec) == [kind == "in" for kind in plan]
    assert np.isnan(result.series["AC101"].distance_m[[k == "missed" for k in plan]]).all()


def test_yaw_is_wrapped_across_180(rng):
    truth = [PosesRecord(0, 0.0, None, [DeckPose("A", "fa18", 50, 5, 179.8)])]
    estimates = [PosesRecord(0, 0.0, None, [DeckPose("x", "fa18", 50.2, 5, -179.9)])]
    result = evaluate_poses(truth, estimates)
    assert result.series["A"].yaw_error_deg[0] == pytest.approx(0.3)
    assert result.assets["A"].in_spec_pct == 100.0


def test_percentiles_match_numpy_over_matched_frames(rng):
    truth = series(200, DeckPose("A", "fa18", 20, 3, -30.0))
    distances = rng.gamma(2.0, 0.3, 200)
    yaw_errors = rng.normal(0, 1.0, 200)
    missed = rng.random(200) < 0.2
    estimates = [
        PosesRecord(
            r.frame,
            r.t,
            None,
            [] if missed[k] else [offset_pose(r.assets[0], distances[k], yaw_errors[k], rng)],
        )
        for k, r in enumerate(truth)
    ]
    row = evaluate_poses(truth, estimates).assets["A"]
    kept = ~missed
    assert row.distance_median_m == pytest.approx(np.median(distances[kept]), abs=1e-9)
    assert row.distance_p95_m == pytest.approx(np.percentile(distances[kept], 95), abs=1e-9)
    assert row.angle_median_deg == pytest.approx(np.median(np.abs(yaw_errors[kept])), abs=1e-9)
    assert row.angle_p95_deg == pytest.approx(np.percentile(np.abs(yaw_errors[kept]), 95), abs=1e-9)
    in_spec = kept & (distances <= 1.0) & (np.abs(yaw_errors) <= 0.5)
    assert row.in_spec_pct == pytest.approx(100 * in_spec.mean())


def test_missing_yaw_fails_aircraft_but_not_people(rng):
    truth = series(4, DeckPose("AC", "fa18", 100, 0, 0.0), DeckPose("P1", "person", 150, 0, 0.0))
    estimates = [
        PosesRecord(
            r.frame, r.t, None, [offset_pose(p, 0.3, None, rng, f"e{i}") for i, p in enumerate(r.assets)]
        )
        for r in truth
    ]
    result = evaluate_poses(truth, estimates)
    assert result.assets["AC"].matched_frames == 4 and result.assets["AC"].in_spec_pct == 0.0
    assert result.assets["AC"].distance_median_m == pytest.approx(0.3)
    assert result.assets["AC"].angle_median_deg is None
    assert result.assets["P1"].in_spec_pct == 100.0 and not result.assets["P1"].heading_scored
    # A person with a wildly wrong heading is still in spec: only distance matters for people.
    turned = [PosesRecord(r.frame, r.t, None, [offset_pose(r.assets[1], 0.3, 90.0, rng)]) for r in truth]
    assert evaluate_poses(truth, turned).assets["P1"].in_spec_pct == 100.0


def test_false_positives_counted_per_frame_and_class(rng):
    truth = series(10, DeckPose("AC", "fa18", 100, 0, 0.0))
    estimates = []
    for r in truth:
        assets = [offset_pose(r.assets[0], 0.1, 0.1, rng)]
        if r.frame % 2 == 0:
            assets.append(DeckPose("ghost", "fa18", 10, 10, 0.0))  # far from any truth
        if r.frame == 3:
            assets.append(DeckPose("wrong", "tractor", r.assets[0].x, 0, 0.0))  # right place, wrong class
        estimates.append(PosesRecord(r.frame, r.t, None, assets))
    result = evaluate_poses(truth, estimates)
    assert list(result.false_positives) == [1, 0, 1, 1, 1, 0, 1, 0, 1, 0]
    assert result.false_positives_by_class == {"fa18": 5, "tractor": 1}
    assert result.overall.false_positives_per_frame == pytest.approx(0.6)
    assert result.assets["AC"].false_positives_per_frame == pytest.approx(0.5)
    assert result.assets["AC"].in_spec_pct == 100.0


def test_observable_mask_restricts_in_spec(rng):
    truth = series(10, DeckPose("AC", "fa18", 100, 0, 0.0))
    hidden = {4, 5, 6}
    estimates = [
        PosesRecord(
            r.frame, r.t, None, [] if r.frame in hidden else [offset_pose(r.assets[0], 0.1, 0.1, rng)]
        )
        for r in truth
    ]
    observable = {
        (f, "AC"): f not in hidden for f in range(10) if f != 9
    }  # frame 9: no entry → not observable
    row = evaluate_poses(truth, estimates, observable=observable).assets["AC"]
    assert row.in_spec_pct == pytest.approx(70.0)
    assert row.observable_frames == 6
    assert row.in_spec_observable_pct == pytest.approx(100.0)
    assert evaluate_poses(truth, estimates).assets["AC"].in_spec_observable_pct is None


def test_timings_against_numpy(rng):
    truth = series(30, DeckPose("AC", "fa18", 100, 0, 0.0))
    seconds = rng.uniform(0.05, 0.2, 30)
    timings = [FrameTiming(f, s, {"detector": s * 0.6, "solver": s * 0.1}) for f, s in enumerate(seconds)]
    result = evaluate_poses(truth, truth, timings=timings)
    assert result.assets["AC"].time_median_ms == pytest.approx(1000 * np.median(seconds))
    assert result.overall.time_p95_ms == pytest.approx(1000 * np.percentile(seconds, 95))
    assert result.timing.stages_median_ms["detector"] == pytest.approx(600 * np.median(seconds))


def test_pooled_row_and_json_is_strict(rng):
    truth = series(10, DeckPose("A", "fa18", 100, 0, 0.0), DeckPose("B", "fa18", 150, 0, 0.0))
    estimates = [PosesRecord(r.frame, r.t, None, [offset_pose(r.assets[0], 0.5, 0.2, rng)]) for r in truth]
    result = evaluate_poses(truth, estimates)
    assert result.overall.frames == 20 and result.overall.in_spec_pct == pytest.approx(50.0)
    assert result.assets["B"].distance_median_m is None
    text = json.dumps(result.to_json(), allow_nan=False)
    assert json.loads(text)["series"]["B"]["distance_m"][0] is None


def test_bad_input_is_a_one_line_error():
    truth = series(3, DeckPose("A", "fa18", 100, 0, 0.0))
    with pytest.raises(PatriotError, match="truth: frame 1 appears twice"):
        evaluate_poses([*truth, truth[1]], truth)
    with pytest.raises(PatriotError, match="estimates: frame 7 has no ground truth"):
        evaluate_poses(truth, [PosesRecord(7, 0.7, None, [])])
    twice = [PosesRecord(0, 0.0, None, [DeckPose("A", "fa18", 1, 0, 0), DeckPose("A", "fa18", 9, 0, 0)])]
    with pytest.raises(PatriotError, match="asset id 'A' appears twice"):
        evaluate_poses(twice, [])
