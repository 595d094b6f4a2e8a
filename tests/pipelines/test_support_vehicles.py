"""The fuel truck and the spotting dolly beside a tow tractor, rendered (`patriot render`, three
cameras at half size) and placed by the oracle from their labelled boxes: a box each, a position
and heading axis each from the boxes, a heading each from the outline fit with the vehicle's mesh,
a track each, a row each in the people-and-vehicles scores."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest

from patriot.cli import main
from patriot.data.rendered import RenderedDataset
from patriot.evaluation.ground_metrics import evaluate_ground, seen_in_boxes
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import run_pipeline
from tests.egl import skip_without_egl

VEHICLES = {  # id: class, start (x, y, yaw), moving along its heading at this speed (m/s)
    "FT1": ("fuel_truck", (252.0, 2.0, 20.0), 2.0),
    "SD1": ("spotting_dolly", (238.0, 16.0, -45.0), 0.0),
    "TR1": ("tractor", (242.0, 6.0, 120.0), 1.5),
}


def scenario() -> dict:
    assets = []
    for name, (class_name, (x, y, yaw), speed) in VEHICLES.items():
        r = math.radians(yaw)
        end = {
            "t": 0.8,
            "x": x + 0.8 * speed * math.cos(r),
            "y": y + 0.8 * speed * math.sin(r),
            "yaw_deg": yaw,
        }
        assets.append(
            {"id": name, "class": class_name, "keyframes": [{"t": 0, "x": x, "y": y, "yaw_deg": yaw}, end]}
        )
    return {"name": "support", "fps": 5, "duration_s": 0.8, "rig": "island", "assets": assets}


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    skip_without_egl()
    folder = tmp_path_factory.mktemp("support")
    path = folder / "scenario.json"
    path.write_text(json.dumps(scenario()))
    out = folder / "render"
    argv = ["render", str(path), "--out", str(out), "--scale", "0.5", "--max-frames", "4"]
    assert main([*argv, "--cameras", "pano_1", "pano_2", "fixed_fwd", "--quiet"]) == 0
    return RenderedDataset(out)


def test_every_vehicle_is_labelled_with_its_class(rendered):
    classes = {(b.asset_id, b.class_name) for b in rendered.frames()[0].boxes}
    assert {(name, spec[0]) for name, spec in VEHICLES.items()} <= classes


def boxes_only(pipeline):
    """``pipeline`` (the oracle) with the vehicles' outline fit off: their poses from the boxes."""
    config = pipeline.ground.config
    off = replace(config.vehicle_outline, enabled=False)
    pipeline.ground = replace(pipeline.ground, config=replace(config, vehicle_outline=off))
    return pipeline


def test_the_oracle_places_each_vehicle_and_its_heading_axis(rendered):
    pipeline = boxes_only(build_pipeline("oracle", solver="deck", noise_px=0.0))
    for frame_set in rendered.frames():
        estimate = pipeline.process(frame_set, rendered.camera_by_name)
        for truth in frame_set.truth.assets:
            found = [p for p in estimate.poses if p.class_name == truth.class_name]
            assert len(found) == 1, truth.id  # one fused pose, however many cameras see it
            pose = found[0]
            # boxes on a half-size image's pixel grid at 40–70 m, fitted by the mesh's hull
            assert math.hypot(pose.x - truth.x, pose.y - truth.y) < 0.3, truth.id
            # two cameras from different sides tell the heading's axis (yaw modulo 180°), within
            # the vehicles' 5°
            assert pose.yaw_deg is not None and pose.yaw_axis, truth.id
            assert abs(math.remainder(pose.yaw_deg - truth.yaw_deg, 180.0)) < 5.0, truth.id


def test_the_outline_fit_places_each_vehicle_and_names_its_front(rendered):
    pipeline = build_pipeline("oracle", solver="deck", noise_px=0.0)
    fronts = 0
    for frame_set in rendered.frames():
        estimate = pipeline.process(frame_set, rendered.camera_by_name)
        assert estimate.stage_counts["vehicle_outline_fits"] >= 2 * len(VEHICLES)
        for truth in frame_set.truth.assets:
            pose = next(p for p in estimate.poses if p.class_name == truth.class_name)
            # the outline's hundreds of edge points pin the pose within the boxes' bound above,
            # and where the mesh's ends differ enough (cab, tank, hitch) the front it names is
            # the right one: the heading itself within 5°, else the axis
            assert pose.outline_points is not None and pose.outline_points >= 40, truth.id
            assert math.hypot(pose.x - truth.x, pose.y - truth.y) < 0.3, truth.id
            period = 180.0 if pose.yaw_axis else 360.0
            assert abs(math.remainder(pose.yaw_deg - truth.yaw_deg, period)) < 5.0, (truth.id, pose.yaw_axis)
            fronts += not pose.yaw_axis
    assert fronts >= 2 * len(rendered.frames())  # the truck's and the dolly's fronts at least


def test_each_vehicle_is_tracked_and_scored_in_its_own_row(rendered):
    run = run_pipeline(rendered, build_pipeline("oracle", solver="deck"), progress=False)
    rows = evaluate_ground(list(rendered.truth.values()), run.tracked, seen=seen_in_boxes(rendered.frames()))
    assert {"fuel_truck", "spotting_dolly", "tractor"} <= set(rows)
    for class_name in ("fuel_truck", "spotting_dolly", "tractor"):
        row = rows[class_name]
        assert row.assets == 1 and row.heading_scored and row.id_switches == 0
        assert row.distance_median_m is not None and row.distance_median_m < 0.3
