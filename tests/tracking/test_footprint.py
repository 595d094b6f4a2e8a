"""One airframe, one aircraft: footprints on the deck, births inside them cut, overlapping tracks merged."""

from __future__ import annotations

import math

import motmetrics
import numpy as np
import pytest

from patriot.assets import load_aircraft
from patriot.records import DeckPose, TypeEvidence, TypeFit
from patriot.tracking import DeckTracker, TrackerConfig
from patriot.tracking.footprint import Footprint, aircraft_footprint, footprint_overlap

FPS = 10.0


def grid_overlap(a: Footprint, b: Footprint, spacing: float = 0.1) -> float:
    """The shared area over the smaller one's, counted on a grid of ``spacing`` m (the reference)."""
    reach = max(a.length, a.width) / 2 + 0.5
    xs = np.arange(a.x - reach, a.x + reach, spacing) + spacing / 2
    ys = np.arange(a.y - reach, a.y + reach, spacing) + spacing / 2
    inside = sum(a.contains(x, y) and b.contains(x, y) for x in xs for y in ys)
    return inside * spacing**2 / min(a.area, b.area)


@pytest.mark.parametrize("case", range(20))
def test_overlap_matches_a_grid_count(case):
    dx, dy, yaw_a, yaw_b = np.random.default_rng(case).uniform([-15, -10, -180, -180], [15, 10, 180, 180])
    a = Footprint(150.0, 5.0, yaw_a, 17.1, 12.3)
    b = Footprint(150.0 + dx, 5.0 + dy, yaw_b, 17.6, 9.6)
    # the grid's error: cells cut by the shared region's edge (perimeter ≤ 2·(17.6 + 12.3) m, a
    # half-cell each side on average) over the smaller area 169 m²: ≈ 0.1 · 60 / 2 / 169 = 0.018
    assert footprint_overlap(a, b) == pytest.approx(grid_overlap(a, b), abs=0.03)


def test_footprints_come_from_the_asset_files():
    e2 = load_aircraft("e2")
    spread = aircraft_footprint("e2", "spread", 0.0, 0.0, 0.0)
    folded = aircraft_footprint("e2", "folded", 0.0, 0.0, 0.0)
    assert (spread.length, spread.width) == (e2.length, e2.span) == (17.6, 24.6)
    assert folded.width == 9.6  # span_folded
    assert aircraft_footprint("person", None, 0.0, 0.0, 0.0) is None


def times(duration_s: float) -> np.ndarray:
    return np.arange(round(duration_s * FPS)) / FPS


def e2_fits(better: str) -> tuple[TypeFit, ...]:
    """Fits of both types to one aircraft's 17 keypoints: ``better`` at 2 px, the other 5 off by 20."""
    good = (2.0,) * 17
    poor = (2.0,) * 12 + (20.0,) * 5
    return tuple(
        TypeFit(name, "folded", good if name == better else poor, 2.0, 17 if name == better else 12)
        for name in ("e2", "fa18")
    )


def one_airframe_as_two_types(
    rng, t: float, moving: bool
) -> tuple[tuple[float, float, float], list[DeckPose]]:
    """A folded E-2 (parked, or taxiing at 2 m/s along +x) measured each step twice: as an E-2
    where it is and, 3 m to port, as an F/A-18 (a wrong-type solve of its keypoints); both with the
    fits of both types (the E-2 fits better)."""
    x, y, yaw = 120.0 + (2.0 * t if moving else 0.0), 10.0, 0.0
    cov = np.diag([0.2**2, 0.2**2, math.radians(0.5) ** 2])
    noise = rng.normal(0.0, [0.2, 0.2, 0.5], size=(2, 3))
    fits = e2_fits("e2")
    return (x, y, yaw), [
        DeckPose("a", "e2", x + noise[0, 0], y + noise[0, 1], yaw + noise[0, 2], 0.9, cov,
                 wings="folded", type_evidence=TypeEvidence((("e2", 0.9),), fits)),
        DeckPose("b", "fa18", x + noise[1, 0], y + 3.0 + noise[1, 1], yaw + noise[1, 2], 0.9, cov,
                 wings="folded", type_evidence=TypeEvidence((("fa18", 0.9),), fits)),
    ]  # fmt: skip


@pytest.mark.parametrize("confirm_at_start", [True, False])
@pytest.mark.parametrize("moving", [False, True])
def test_one_airframe_measured_as_two_types_3_m_apart_is_one_track(rng, confirm_at_start, moving):
    tracker = DeckTracker(TrackerConfig(confirm_at_start=confirm_at_start))
    accumulator = motmetrics.MOTAccumulator(auto_id=True)
    numbers: dict[str, int] = {}
    for t in times(10.0):
        truth, detections = one_airframe_as_two_types(rng, t, moving)
        reported = tracker.update(t, detections)
        track_xy = np.array([[p.x, p.y] for p in reported]).reshape(-1, 2)
        # within 2 m of the truth: the track may be pulled by the 3 m-off duplicate at most halfway
        distances = motmetrics.distances.norm2squared_matrix(np.array([truth[:2]]), track_xy, max_d2=4.0)
        accumulator.update([1], [numbers.setdefault(p.id, len(numbers)) for p in reported], distances)
        if reported:
            assert [p.class_name for p in reported] == ["e2"]
    summary = motmetrics.metrics.create().compute(
        accumulator, metrics=["num_switches", "num_false_positives", "num_misses", "num_unique_objects"]
    )
    assert summary["num_switches"].iloc[0] == 0
    assert summary["num_false_positives"].iloc[0] == 0  # never a second aircraft
    # without confirm_at_start the track is reported from its third hit (confirm_hits)
    assert summary["num_misses"].iloc[0] == (0 if confirm_at_start else 2)
    assert len(numbers) == 1 and len(tracker.tracks) == 1
    (track,) = tracker.tracks
    assert track.class_name == "e2" and track.type_confidence > 0.9
    assert track.wings == "folded"


def test_two_tracks_of_one_airframe_are_merged_into_the_older():
    """Two aircraft tracks, confirmed 20 m apart; the younger one's detections then come 2 m from
    the older's airframe (a biased estimate of it): a track cannot be born there, but an established
    one can come there. After ``merge_after_steps`` steps of overlap one track is left, the older id."""
    config = TrackerConfig(confirm_at_start=True)
    tracker = DeckTracker(config)
    a = DeckPose("a", "fa18", 100.0, 0.0, 0.0, 0.9, wings="spread")
    tracker.update(0.0, [a, DeckPose("b", "fa18", 120.0, 0.0, 0.0, 0.9)])
    ids = [p.id for p in tracker.update(0.1, [a, DeckPose("b", "fa18", 120.0, 0.0, 0.0, 0.9)])]
    assert ids == ["T001", "T002"]
    overlaps, counts = [], []
    for step in range(2, 150):
        t = step / FPS
        x_b = max(102.0, 120.0 - 0.3 * (step - 1))  # closes in at 3 m/s, then holds 2 m off
        reported = tracker.update(t, [a, DeckPose("b", "fa18", x_b, 0.0, 0.0, 0.9)])
        counts.append(len(reported))
        if len(reported) == 1:
            break
        prints = [aircraft_footprint(p.class_name, p.wings, p.x, p.y, p.yaw_deg) for p in reported]
        overlaps.append(footprint_overlap(*prints))
    assert [p.id for p in tracker.update(t + 0.1, [a])] == ["T001"]
    # merged at the step after the ``merge_after_steps``-th in a row with the reported footprints
    # sharing ≥ merge_overlap (the tracker reports its tracks after a merge, so the last overlapping
    # step seen here is the one before the merge)
    first = next(i for i, overlap in enumerate(overlaps) if overlap >= config.merge_overlap)
    assert all(overlap >= config.merge_overlap for overlap in overlaps[first:])
    assert counts.index(1) == first + config.merge_after_steps - 1


def test_two_aircraft_parked_side_by_side_keep_their_tracks(rng):
    """F/A-18s with folded wings spotted 9 m apart (beyond the 8.4 m folded span) and nose to tail
    18 m apart (beyond the 17.1 m length): footprints touch at most, four tracks stay."""
    spots = [(100.0, 0.0), (100.0, 9.0), (118.0, 0.0), (118.0, 9.0)]
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True))
    cov = np.diag([0.2**2, 0.2**2, math.radians(0.5) ** 2])
    for t in times(10.0):
        detections = [
            DeckPose(f"d{i}", "fa18", x + rng.normal(0, 0.2), y + rng.normal(0, 0.2), rng.normal(0, 0.5), 0.9,
                     cov, wings="folded")
            for i, (x, y) in enumerate(spots)
        ]  # fmt: skip
        reported = tracker.update(t, detections)
        assert sorted(p.id for p in reported) == ["T001", "T002", "T003", "T004"]
