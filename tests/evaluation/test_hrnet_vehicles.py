"""benchmarks/hrnet_vehicles.py puts each truth vehicle time step on the first stage of the hrnet
pipeline that lost it: checked on its box matching, its stage order, its tracked-vehicle matching
and its stand-in that hands the labelled vehicle boxes to the pipeline."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from patriot.data.rendered import FrameSet, TrueBox
from patriot.records import DeckPose, Detections

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bench():
    path = ROOT / "benchmarks" / "hrnet_vehicles.py"
    spec = importlib.util.spec_from_file_location("hrnet_vehicles", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["hrnet_vehicles"] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


def frame_with(boxes: list[TrueBox]) -> FrameSet:
    return FrameSet(frame=3, t=0.6, image_paths={}, boxes=boxes)


def test_labelled_boxes_match_one_to_one_right_class_and_above_the_score(bench):
    truth = [
        TrueBox("T1", "tractor", "c", np.array([100.0, 100.0, 120.0, 110.0])),
        TrueBox("T2", "tractor", "c", np.array([0.0, 0.0, 10.0, 10.0])),
        TrueBox("P1", "person", "c", np.array([300.0, 300.0, 305.0, 315.0])),  # not a vehicle
    ]
    # box 0 overlaps T1 by 180/250 = 0.72; box 1 overlaps T2 by 50/150 = 1/3 (< 0.5: no match);
    # box 2 is T1's too but weaker (one to one: T1 keeps the better overlap); box 3 is an F/A-18
    # (not a vehicle); box 4 overlaps nothing: a false vehicle box
    found = Detections(
        "c",
        np.array(
            [
                [102, 100, 125, 110],
                [5, 0, 15, 10],
                [100, 100, 130, 112],
                [100, 100, 120, 110],
                [500, 500, 540, 520],
            ],
            float,
        ),
        np.array([0.4, 0.9, 0.8, 0.9, 0.35]),
        ["tractor", "tractor", "tractor", "fa18", "tractor"],
    )
    matches, false_boxes = bench.match_boxes(frame_with(truth), {"c": found}, 0.3)
    by_id = {m.asset_id: m for m in matches}
    assert set(by_id) == {"T1", "T2"}
    # T1: box 0 (IoU 0.72) and box 2 (IoU 200/360 = 0.56) both pass; the Hungarian method on IoU
    # takes the larger overlap
    assert by_id["T1"].score == pytest.approx(0.4)
    assert by_id["T1"].width_px == pytest.approx(20.0)
    assert by_id["T2"].score == 0.0
    assert false_boxes == 1
    # above the boxes' score nothing matches, and the false box is not counted
    matches, false_boxes = bench.match_boxes(frame_with(truth), {"c": found}, 0.95)
    assert all(m.score == 0.0 for m in matches) and false_boxes == 0


def test_recall_counts_a_box_at_its_best_matched_score_per_width_bin(bench):
    matches = [
        bench.BoxMatch(0, "c", "A", 10.0, 0.25),
        bench.BoxMatch(0, "c", "B", 30.0, 0.0),
        bench.BoxMatch(0, "c", "C", 50.0, 0.6),
        bench.BoxMatch(0, "c", "D", 90.0, 0.35),
    ]
    table = bench.recall_table(matches, [0.3, 0.2])
    assert table["0.3"]["recall_pct"] == 50.0  # C and D
    assert table["0.2"]["recall_pct"] == 75.0  # and A
    assert table["0.3"]["recall_0-20px_pct"] == 0.0 and table["0.2"]["recall_0-20px_pct"] == 100.0
    assert table["0.3"]["recall_20-40px_pct"] == 0.0
    assert table["0.3"]["recall_80-infpx_pct"] == 100.0 and table["0.3"]["boxes_80-infpx"] == 1


def vehicle(x: float, y: float, yaw: float | None, name: str = "tractor") -> DeckPose:
    return DeckPose(id="", class_name=name, x=x, y=y, yaw_deg=yaw)


def test_the_first_lost_stage_follows_the_pipeline(bench):
    truth = DeckPose(id="T1", class_name="tractor", x=10.0, y=0.0, yaw_deg=30.0)
    good = [vehicle(10.3, 0.0, 30.0 + 180.0 - 2.0)]  # 0.3 m off, axis 2° off (yaw modulo 180°)
    assert bench.first_lost_stage(truth, False, False, good, None) == "unseen"
    assert bench.first_lost_stage(truth, True, False, good, (0.0, 6.0)) == "detector"
    # a track in spec is in spec even where no box or pose of the step is (it coasts)
    assert bench.first_lost_stage(truth, False, False, [], (0.2, 4.0)) == "in_spec"
    assert bench.first_lost_stage(truth, True, True, [vehicle(11.5, 0.0, 30.0)], None) == "placement"
    assert bench.first_lost_stage(truth, True, True, [vehicle(10.0, 0.0, 40.0)], None) == "fit"
    assert bench.first_lost_stage(truth, True, True, [vehicle(10.0, 0.0, None)], None) == "fit"
    assert bench.first_lost_stage(truth, True, True, good, None) == "tracker"
    assert bench.first_lost_stage(truth, True, True, good, (0.2, math.inf)) == "tracker"  # no heading
    assert bench.first_lost_stage(truth, True, True, good, (0.2, 4.0)) == "in_spec"
    # a pose of another class is not the vehicle's
    assert bench.first_lost_stage(truth, True, True, [vehicle(10.0, 0.0, 30.0, "fuel_truck")], None) == (
        "placement"
    )


def test_tracked_vehicles_are_matched_one_to_one_within_the_gate(bench):
    truth = [
        DeckPose(id="A", class_name="tractor", x=0.0, y=0.0, yaw_deg=170.0),
        DeckPose(id="B", class_name="tractor", x=3.0, y=0.0, yaw_deg=0.0),
        DeckPose(id="C", class_name="tractor", x=50.0, y=0.0, yaw_deg=0.0),
    ]
    tracked = [
        vehicle(2.0, 0.0, None),  # nearer B (1 m) than A (2 m)
        vehicle(0.5, 0.0, -170.0),  # A's: 0.5 m, heading 20° off across ±180°
        vehicle(58.0, 0.0, 0.0),  # 8 m from C: beyond the 5 m gate
        DeckPose(id="", class_name="fa18", x=50.0, y=0.0, yaw_deg=0.0),  # not a vehicle
    ]
    errors = bench.tracked_errors(truth, tracked)
    assert set(errors) == {"A", "B"}
    assert errors["A"] == pytest.approx((0.5, 20.0))
    assert errors["B"][0] == pytest.approx(1.0) and math.isinf(errors["B"][1])


class StageStandIn:
    """A detector stage with fixed aircraft and ground detections."""

    def __init__(self):
        self.device = "cpu"
        self.last_ground = {
            "c": Detections(
                "c",
                np.array([[0, 0, 5, 12], [40, 40, 60, 50]], float),
                np.array([0.7, 0.2]),
                ["person", "tractor"],
            )
        }

    def __call__(self, images):
        return {"c": Detections("c", np.array([[1, 1, 9, 9]], float), np.array([0.9]), ["fa18"])}


def test_the_labelled_stand_in_swaps_only_the_vehicle_boxes(bench):
    stage = bench.LabelledVehicles(StageStandIn())
    stage.frame_set = frame_with(
        [
            TrueBox("T1", "tractor", "c", np.array([100.0, 100.0, 130.0, 115.0])),
            TrueBox("Q1", "fuel_truck", "c", np.array([200.0, 100.0, 260.0, 130.0])),
            TrueBox("T2", "tractor", "other", np.array([1.0, 1.0, 2.0, 2.0])),  # another camera's
            TrueBox("P1", "person", "c", np.array([0.0, 0.0, 5.0, 12.0])),
        ]
    )
    aircraft = stage({"c": np.zeros((4, 4, 3), np.uint8)})
    assert aircraft["c"].class_names == ["fa18"]  # the aircraft boxes are the stage's own
    ground = stage.last_ground["c"]
    assert ground.class_names == ["person", "tractor", "fuel_truck"]  # the detector's person kept
    np.testing.assert_array_equal(ground.boxes[1:], [[100, 100, 130, 115], [200, 100, 260, 130]])
    np.testing.assert_array_equal(ground.confidence, [0.7, 1.0, 1.0])
    assert stage.device == "cpu"  # everything else is the stage's
