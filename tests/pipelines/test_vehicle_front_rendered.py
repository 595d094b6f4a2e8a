"""Tow tractors rendered under a low sun (`patriot render`, at half size), tracked from the oracle's
outline-refined poses. Two driving (three cameras), one on, one then backing up slowly: each track's
front is the renderer's, also (once they drive) when every front the outline names is the reversed
one. Two parked (two cameras): each track's front, where it has one, is the renderer's."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest

from patriot.cli import main
from patriot.data.rendered import RenderedDataset
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import default_tracker, run_pipeline
from patriot.records import DeckPose, PosesRecord
from tests.egl import skip_without_egl

DT = 0.2  # s, 5 fps
DURATION_S = 3.0


def keyframes(x: float, y: float, heading_deg: float, speeds: list[tuple[float, float]]) -> list[dict]:
    """Keyframes of a tractor facing ``heading_deg`` throughout, moving along it at each (until
    [s], speed [m/s]) of ``speeds`` in turn (negative: backing up)."""
    r = math.radians(heading_deg)
    frames = [{"t": 0.0, "x": x, "y": y, "yaw_deg": heading_deg}]
    t, s = 0.0, 0.0
    for until, speed in speeds:
        s += speed * (until - t)
        t = until
        frames.append({"t": t, "x": x + s * math.cos(r), "y": y + s * math.sin(r), "yaw_deg": heading_deg})
    return frames


TRACTORS = {
    "DRIVE": keyframes(224.0, 5.0, -25.0, [(DURATION_S, 2.0)]),
    "BACK": keyframes(258.0, 10.0, -60.0, [(1.6, 2.0), (DURATION_S, -1.0)]),
}


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    skip_without_egl()
    folder = tmp_path_factory.mktemp("vehicle-front")
    scenario = {
        "name": "tractors-low-sun",
        "fps": round(1 / DT),
        "duration_s": DURATION_S,
        "seed": 5,
        "environment": {"sun_elevation_deg": 6, "sun_azimuth_deg": 255, "overcast": 0.3, "haze": 0.2},
        "rig": "island",
        "assets": [
            {"id": name, "class": "tractor", "paint": "yellow", "keyframes": frames}
            for name, frames in TRACTORS.items()
        ],
    }
    path = folder / "scenario.json"
    path.write_text(json.dumps(scenario))
    out = folder / "render"
    argv = ["render", str(path), "--out", str(out), "--scale", "0.5", "--quiet"]
    assert main([*argv, "--cameras", "pano_1", "pano_2", "fixed_fwd"]) == 0
    return RenderedDataset(out)


def assert_right_fronts(rendered: RenderedDataset, tracked: list[PosesRecord], from_t: float = 0.0) -> None:
    """Every tracked tractor heading, once given, has the renderer's end in front (from ``from_t``
    [s] on), and both tractors end within the vehicles' 5° (the outline fit's heading is good to a
    degree or two at these ranges): the one backing up kept the front it drove with."""
    last_headings = {}
    for record in tracked:
        if record.t < from_t:
            continue
        for true in rendered.truth[record.frame].assets:
            near = [
                p
                for p in record.assets
                if p.class_name == "tractor" and math.hypot(p.x - true.x, p.y - true.y) < 1.0
            ]
            assert len(near) == 1, (record.frame, true.id)
            if near[0].yaw_deg is None:
                continue
            error = abs(math.remainder(near[0].yaw_deg - true.yaw_deg, 360.0))
            assert error < 90.0, (record.frame, true.id, near[0].yaw_deg, true.yaw_deg)  # the right end
            last_headings[true.id] = error
    assert set(last_headings) == set(TRACTORS)
    assert all(error < 5.0 for error in last_headings.values()), last_headings


def without_size_gate(pipeline):
    """``pipeline`` (the oracle) fitting every vehicle's outline, however few pixels a metre it
    spans: ``DRIVE`` is seen by the wide fixed camera alone, at 6.6 px a metre at half size, under
    the pipelines' gate (8), and these tests are of the front rule, not of the gate."""
    config = pipeline.ground.config
    ungated = replace(config.vehicle_outline, min_px_per_m=0.0)
    pipeline.ground = replace(pipeline.ground, config=replace(config, vehicle_outline=ungated))
    return pipeline


def test_each_tractors_track_has_the_renderers_front(rendered):
    pipeline = without_size_gate(build_pipeline("oracle", solver="deck", noise_px=0.5))
    run = run_pipeline(rendered, pipeline, progress=False)
    assert_right_fronts(rendered, run.tracked)


def reversed_front(pose: DeckPose) -> DeckPose:
    """``pose`` with the other end named its front, where the outline fit named one."""
    if pose.class_name != "tractor" or pose.yaw_deg is None or pose.yaw_axis:
        return pose
    return replace(pose, yaw_deg=math.remainder(pose.yaw_deg + 180.0, 360.0))


def test_each_tractors_track_has_the_renderers_front_though_every_named_front_is_reversed(rendered):
    pipeline = without_size_gate(build_pipeline("oracle", solver="deck", noise_px=0.5))
    tracker = default_tracker()
    tracked, named = [], 0
    for frame_set in rendered.frames():
        estimate = pipeline.process(frame_set, rendered.camera_by_name)
        poses = [reversed_front(p) for p in estimate.poses]
        named += sum(p.class_name == "tractor" and p.yaw_deg is not None and not p.yaw_axis for p in poses)
        for index, pose in enumerate(poses):
            pose.id = pose.id or f"D{index}"
        tracked.append(PosesRecord(frame_set.frame, frame_set.t, None, tracker.update(frame_set.t, poses)))
    assert named >= len(rendered.frames())  # the outline named (the wrong) fronts on many steps
    # the first named front is taken while the tracks' speeds are not yet known; within a second
    # (5 steps) both tractors drive at 2 m/s and their travel has named the right end
    assert_right_fronts(rendered, tracked, from_t=1.0)


PARKED = {  # deck x, y m, heading degrees
    "PK1": (215.0, -4.0, -120.0),
    "PK2": (258.0, 4.0, 40.0),
    "PK3": (200.0, 16.0, 95.0),
    "PK4": (275.0, -12.0, -15.0),
    "PK5": (245.0, 18.0, 160.0),
    "PK6": (228.0, -10.0, 30.0),
}


@pytest.fixture(scope="module")
def parked_low_sun(tmp_path_factory):
    skip_without_egl()
    folder = tmp_path_factory.mktemp("parked-low-sun")
    scenario = {
        "name": "tractors-parked-low-sun",
        "fps": round(1 / DT),
        "duration_s": 2.0,
        "seed": 9,
        "environment": {"sun_elevation_deg": 6, "sun_azimuth_deg": 250, "overcast": 0.2, "haze": 0.15},
        "rig": "island",
        "assets": [
            {
                "id": name,
                "class": "tractor",
                "paint": "white",
                "keyframes": [{"t": 0.0, "x": x, "y": y, "yaw_deg": heading}],
            }
            for name, (x, y, heading) in PARKED.items()
        ],
    }
    path = folder / "scenario.json"
    path.write_text(json.dumps(scenario))
    out = folder / "render"
    argv = ["render", str(path), "--out", str(out), "--scale", "0.5", "--quiet"]
    assert main([*argv, "--cameras", "pano_2", "fixed_fwd"]) == 0
    return RenderedDataset(out)


def test_a_parked_tractor_in_low_sun_gets_its_front_or_none_never_the_other_end(parked_low_sun):
    # tractors that never move: the front comes from the outline's named ends alone; a step may
    # leave it unknown ("not sure"), never give the reversed end
    run = run_pipeline(parked_low_sun, build_pipeline("oracle", solver="deck", noise_px=1.0), progress=False)
    errors: dict[str, list[float | None]] = {name: [] for name in PARKED}
    for record in run.tracked:
        for true in parked_low_sun.truth[record.frame].assets:
            near = [p for p in record.assets if math.hypot(p.x - true.x, p.y - true.y) < 1.0]
            assert len(near) == 1, (record.frame, true.id)
            heading = near[0].yaw_deg
            errors[true.id].append(
                None if heading is None else abs(math.remainder(heading - true.yaw_deg, 360.0))
            )
    for name, per_step in errors.items():
        assert all(e is None or e < 90.0 for e in per_step), (name, per_step)  # never the reversed end
    # and mostly told: within the vehicles' 5° on at least half of all the tractors' steps
    every = [e for per_step in errors.values() for e in per_step]
    assert sum(e is not None and e < 5.0 for e in every) >= len(every) / 2, errors
