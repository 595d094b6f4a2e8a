"""The vehicles' outline fit (patriot.pipelines.vehicle_outline) against the renderer's truth: a tow
tractor beside an F/A-18 (`patriot render`, two cameras at half size), fitted from starts off its
pose, with and without a heading axis; the rules that turn fits into a pose; the gate on a
vehicle's size in the image and the step's budget of fits."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from patriot.assets import load_vehicle
from patriot.cli import main
from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from patriot.geometry.outline import OutlineFit, OutlineView, edge_gradients, view_inliers
from patriot.pipelines.vehicle_outline import (
    VehicleOutlineConfig,
    VehicleOutlineFit,
    fit_vehicle,
    front_cameras,
    occluder_mask,
    outline_point_count,
    pixels_per_metre,
    refine_vehicles,
    refined_pose,
    shift_gate_m,
    start_headings,
)
from patriot.records import DeckPose
from tests.egl import skip_without_egl

TRACTOR = (240.0, -2.0, 30.0)  # deck x, y metres, heading degrees
AIRCRAFT = (232.0, -10.0, 10.0)
CAMERAS = ("pano_2", "fixed_fwd")


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    skip_without_egl()
    folder = tmp_path_factory.mktemp("vehicle-outline")
    assets = [
        {"id": name, "class": class_name, "keyframes": [{"t": 0, "x": x, "y": y, "yaw_deg": yaw}]}
        for name, class_name, (x, y, yaw) in (("TR1", "tractor", TRACTOR), ("AC1", "fa18", AIRCRAFT))
    ]
    scenario = {"name": "tow", "fps": 5, "duration_s": 0.0, "rig": "island", "assets": assets}
    path = folder / "scenario.json"
    path.write_text(json.dumps(scenario))
    out = folder / "render"
    argv = ["render", str(path), "--out", str(out), "--scale", "0.5", "--max-frames", "1", "--quiet"]
    assert main([*argv, "--cameras", *CAMERAS]) == 0
    dataset = RenderedDataset(out)
    frame_set = dataset.frames()[0]
    images = {name: cv2.imread(str(p)) for name, p in frame_set.image_paths.items()}
    return dataset.camera_by_name, images


def tractor_pose(x: float, y: float, yaw_deg: float | None, **extra) -> DeckPose:
    return DeckPose("", "tractor", x, y, yaw_deg, cameras=CAMERAS, member_ids=("a", "b"), **extra)


def views(rendered, pose: DeckPose, others: list[DeckPose]) -> list[OutlineView]:
    cameras, images = rendered
    return [
        OutlineView(
            cameras[n],
            edge_gradients(images[n]),
            occluder_mask(cameras[n], pose, others, images[n].shape[:2], 2),
        )
        for n in CAMERAS
    ]


@pytest.mark.parametrize("start_yaw", [TRACTOR[2] + 4.0, None], ids=["from-an-axis", "sweep"])
def test_the_fit_finds_the_tractors_pose_and_front_from_a_start_off_it(rendered, start_yaw):
    # the start: 0.3 m off (a hull fit to boxes is off by tenths) and, with an axis, 4° and the
    # axis's reverse; without one, the sweep
    axis = None if start_yaw is None else math.remainder(start_yaw, 180.0)
    pose = tractor_pose(TRACTOR[0] + 0.2, TRACTOR[1] - 0.22, axis, yaw_axis=axis is not None)
    result = fit_vehicle(pose, views(rendered, pose, [pose]))
    assert result.fit is not None and result.fits == (6 if axis is not None else 12)
    refined = refined_pose(pose, result, VehicleOutlineConfig())
    # a half-size frame's pixel is 6–9 cm at these ranges, and the fit meets hundreds of edge
    # points to a fraction of one: within 5 cm and 1°, with the front named
    assert math.hypot(refined.x - TRACTOR[0], refined.y - TRACTOR[1]) < 0.05
    assert not refined.yaw_axis
    assert abs(math.remainder(refined.yaw_deg - TRACTOR[2], 360.0)) < 1.0
    assert refined.outline_points >= 40


def test_a_nearer_aircraft_is_blocked_and_the_fit_refines_only_vehicles(rendered):
    cameras, images = rendered
    aircraft = DeckPose("A", "fa18", *AIRCRAFT, wings="spread")
    tractor = tractor_pose(TRACTOR[0] + 0.2, TRACTOR[1], TRACTOR[2] - 183.0, yaw_axis=True)
    masks = [occluder_mask(cameras[n], tractor, [aircraft, tractor], images[n].shape[:2], 2) for n in CAMERAS]
    nearer = [
        np.linalg.norm(cameras[n].center[:2] - AIRCRAFT[:2])
        < np.linalg.norm(cameras[n].center[:2] - TRACTOR[:2])
        for n in CAMERAS
    ]
    # blocked only where the aircraft is the nearer of the two (and in the picture)
    assert all(near for mask, near in zip(masks, nearer, strict=True) if mask is not None)
    assert any(mask is not None and mask.any() for mask in masks)
    poses, fits = refine_vehicles([aircraft, tractor], {"tractor"}, images, cameras)
    assert poses[0] is aircraft and fits == 6
    assert math.hypot(poses[1].x - TRACTOR[0], poses[1].y - TRACTOR[1]) < 0.05


def test_without_images_or_disabled_the_boxes_pose_stands(rendered):
    cameras, images = rendered
    tractor = tractor_pose(*TRACTOR)
    assert refine_vehicles([tractor], {"tractor"}, {}, cameras) == ([tractor], 0)
    off = VehicleOutlineConfig(enabled=False)
    assert refine_vehicles([tractor], {"tractor"}, images, cameras, off) == ([tractor], 0)


def test_the_start_headings_and_the_shift_gate():
    config = VehicleOutlineConfig()
    assert start_headings(tractor_pose(0, 0, 10.0), config) == [10.0, 4.0, 16.0, 190.0, 184.0, 196.0]
    assert start_headings(tractor_pose(0, 0, None), config) == [30.0 * i for i in range(12)]
    assert shift_gate_m(tractor_pose(0, 0, 10.0), config) == config.min_shift_gate_m
    covariance = np.diag([0.04, 0.01, 0.001])  # σ 0.2 m along x: 3σ beyond the floor
    assert shift_gate_m(tractor_pose(0, 0, 10.0, covariance=covariance), config) == pytest.approx(0.6)
    # without an axis: half the tractor's length less its width (its asset: 3.7 m × 1.9 m)
    tractor = load_vehicle("tractor")
    half_turn = 0.5 * (tractor.length - tractor.width)
    assert shift_gate_m(tractor_pose(0, 0, None), config) == pytest.approx(half_turn)
    assert shift_gate_m(tractor_pose(0, 0, None, covariance=covariance), config) == pytest.approx(half_turn)
    plain = replace(config, axisless_gate=False)
    assert shift_gate_m(tractor_pose(0, 0, None), plain) == config.min_shift_gate_m


def test_a_fit_without_an_axis_may_move_as_far_as_the_body_turns_in_its_box(rendered):
    # the boxes' position 0.7 m off the tractor and no axis: the sweep's fits land on it
    # (within 5 cm and 1°, the front named), beyond the 0.5 m that gates a pose with an axis
    offset = 0.7 / math.sqrt(2.0)
    pose = tractor_pose(TRACTOR[0] + offset, TRACTOR[1] - offset, None)
    refined, _ = refine_vehicles([pose], {"tractor"}, rendered[1], rendered[0])
    assert math.hypot(refined[0].x - TRACTOR[0], refined[0].y - TRACTOR[1]) < 0.05
    assert abs(math.remainder(refined[0].yaw_deg - TRACTOR[2], 360.0)) < 1.0
    plain = VehicleOutlineConfig(axisless_gate=False)
    assert refine_vehicles([pose], {"tractor"}, rendered[1], rendered[0], plain)[0][0].yaw_deg is None


def fit(yaw_deg: float, median_px: float) -> OutlineFit:
    return OutlineFit(1.0, 2.0, math.radians(yaw_deg), np.eye(3) * 1e-4, [], 0.4, 0.8, 120, median_px)


def test_the_front_is_named_where_the_closest_fits_end_also_holds_more_of_the_outline_on_edges():
    config = VehicleOutlineConfig()
    pose = tractor_pose(0.0, 0.0, 20.0, yaw_axis=True)
    named = refined_pose(pose, VehicleOutlineFit(fit(-160.0, 0.2), (0.8, 0.7), 6), config)
    assert (named.x, named.y, named.yaw_axis) == (1.0, 2.0, False)
    assert named.yaw_deg == pytest.approx(-160.0) and named.front_evidence == pytest.approx(0.1)
    # the reversed fits hold more of the outline though the closest fit faces -160°: the cues
    # disagree, not sure (the axis)
    split = refined_pose(pose, VehicleOutlineFit(fit(-160.0, 0.2), (0.6, 0.75), 6), config)
    assert split.yaw_axis and split.yaw_deg == pytest.approx(20.0) and split.front_evidence is None
    # the ends hold as much as each other: the axis in (−90°, 90°], no front named
    axis = refined_pose(pose, VehicleOutlineFit(fit(-160.0, 0.2), (0.7, 0.69), 6), config)
    assert axis.yaw_axis and axis.yaw_deg == pytest.approx(20.0) and axis.front_evidence is None
    assert np.allclose(axis.covariance, np.eye(3) * 1e-4 * config.covariance_inflation)
    assert refined_pose(pose, VehicleOutlineFit(None, (0.0, 0.0), 6), config) is pose


def test_a_front_is_named_only_where_its_margin_stands_out_of_the_shares_noise():
    config = VehicleOutlineConfig()
    pose = tractor_pose(0.0, 0.0, 20.0, yaw_axis=True)
    # ends at 0.72 / 0.65 (mean p 0.685): over n points the margin's noise is sqrt(2 p (1 - p) / n),
    # here written out: 0.0681 over 93 points (the margin 0.07 is 1.03 of it), 0.0340 over 373 (2.06)
    few = VehicleOutlineFit(fit(-160.0, 0.2), (0.72, 0.65), 6, front_points=93)
    many = replace(few, front_points=373)
    assert few.front_noise() == pytest.approx(math.sqrt(2 * 0.685 * 0.315 / 93))
    assert refined_pose(pose, few, config).yaw_axis  # 1.03 sigma: not sure
    named = refined_pose(pose, many, config)  # 2.06 sigma
    assert not named.yaw_axis and named.yaw_deg == pytest.approx(-160.0)
    # no points counted for the scores: no front
    assert refined_pose(pose, replace(few, front_points=0), config).yaw_axis


def test_a_vehicle_too_few_pixels_in_the_image_is_not_fitted(rendered):
    cameras, images = rendered
    tractor = tractor_pose(TRACTOR[0] + 0.2, TRACTOR[1], TRACTOR[2] - 3.0, yaw_axis=True)
    resolution = pixels_per_metre(tractor, [cameras[n] for n in CAMERAS])
    # pano_2 (f 1078 px at half size) 60 m from the tractor's middle: 18 px a metre
    assert 15.0 < resolution < 20.0
    small = VehicleOutlineConfig(min_px_per_m=resolution + 0.1, small_min_px_per_m=resolution + 0.1)
    poses, fits = refine_vehicles([tractor], {"tractor"}, images, cameras, small)
    assert poses == [tractor] and fits == 0
    poses, fits = refine_vehicles(
        [tractor], {"tractor"}, images, cameras, replace(small, min_px_per_m=resolution - 0.1)
    )
    assert fits == 6 and math.hypot(poses[0].x - TRACTOR[0], poses[0].y - TRACTOR[1]) < 0.05


def test_a_vehicle_under_the_size_gate_takes_its_fit_only_where_it_names_its_front_clearly(rendered):
    cameras, images = rendered
    tractor = tractor_pose(TRACTOR[0] + 0.2, TRACTOR[1], TRACTOR[2] - 3.0, yaw_axis=True)
    resolution = pixels_per_metre(tractor, [cameras[n] for n in CAMERAS])
    result = fit_vehicle(tractor, views(rendered, tractor, [tractor]))
    evidence = result.front_evidence  # this render's fit names the renderer's front
    assert evidence > 0.0 and abs(math.remainder(math.degrees(result.fit.yaw) - TRACTOR[2], 360.0)) < 1.0
    below = VehicleOutlineConfig(min_px_per_m=resolution + 0.1, small_min_px_per_m=resolution - 0.1)
    clear = replace(below, small_front_margin=evidence - 0.01)
    poses, fits = refine_vehicles([tractor], {"tractor"}, images, cameras, clear)
    assert fits == 6 and not poses[0].yaw_axis
    assert math.hypot(poses[0].x - TRACTOR[0], poses[0].y - TRACTOR[1]) < 0.05
    unclear = replace(below, small_front_margin=evidence + 0.01)
    poses, fits = refine_vehicles([tractor], {"tractor"}, images, cameras, unclear)
    assert fits == 6 and poses == [tractor]  # fitted, but the boxes' pose stands


def test_the_step_budget_fits_the_largest_vehicles_first_and_marks_the_rest_unrefined(rendered):
    cameras, images = rendered
    near = tractor_pose(TRACTOR[0] + 0.2, TRACTOR[1], TRACTOR[2] - 3.0, yaw_axis=True)
    far = tractor_pose(TRACTOR[0] + 150.0, TRACTOR[1] + 20.0, 0.0, yaw_axis=True)  # mostly out of view
    sizes = [outline_point_count(p, views(rendered, p, [near, far])) for p in (near, far)]
    assert sizes[0] > sizes[1]
    # one vehicle's six starts fit within a budget of 6 fits, not two vehicles' 12
    budget = VehicleOutlineConfig(max_fits_per_step=6, min_px_per_m=0.0)  # no size gate
    poses, fits = refine_vehicles([far, near], {"tractor"}, images, cameras, budget)
    assert fits == 6
    assert poses[0] == replace(far, outline="unrefined")
    assert math.hypot(poses[1].x - TRACTOR[0], poses[1].y - TRACTOR[1]) < 0.05
    # no time left: none fitted, both kept as the boxes placed them
    poses, fits = refine_vehicles(
        [far, near], {"tractor"}, images, cameras, replace(budget, max_fits_per_step=None, budget_s=0.0)
    )
    assert fits == 0 and [p.outline for p in poses] == ["unrefined", "unrefined"]


def camera_px_per_m(camera, x: float, y: float, height_m: float) -> float:
    """Pixels a metre at (x, y, height_m) in ``camera``: sqrt(fx fy) over the range, written
    out here from the intrinsics and the camera's centre."""
    focal = math.sqrt(camera.K[0, 0] * camera.K[1, 1])
    return focal / float(np.linalg.norm(camera.center - np.array([x, y, height_m])))


def test_the_ends_are_scored_in_the_cameras_fine_enough_to_tell_them(rendered):
    cameras, _ = rendered
    tractor = tractor_pose(TRACTOR[0] + 0.2, TRACTOR[1], TRACTOR[2] - 3.0, yaw_axis=True)
    seen = views(rendered, tractor, [tractor])
    height = load_vehicle("tractor").height
    resolution = {n: camera_px_per_m(cameras[n], tractor.x, tractor.y, 0.5 * height) for n in CAMERAS}
    fine, coarse = sorted(CAMERAS, key=resolution.get, reverse=True)
    assert resolution[fine] > resolution[coarse]
    between = VehicleOutlineConfig(front_view_min_px_per_m=0.5 * (resolution[fine] + resolution[coarse]))
    assert front_cameras(tractor, seen, between) == {fine}
    # the fit's per-camera inliers add up to the pooled share it reports
    result = fit_vehicle(tractor, seen)
    counts = view_inliers(result.fit)
    assert set(counts) == set(CAMERAS)
    assert sum(i for i, _ in counts.values()) == result.fit.inliers
    searched = sum(s for _, s in counts.values())
    assert sum(i for i, _ in counts.values()) / searched == pytest.approx(result.fit.inlier_fraction)
    # with the coarser camera left out of the scores, they are the finer camera's own fits'
    scored = fit_vehicle(tractor, seen, between)
    alone = fit_vehicle(tractor, [v for v in seen if v.camera.name == fine])
    assert scored.end_scores == pytest.approx(alone.end_scores)
    assert scored.fits == 12  # six starts in both cameras, six in the finer alone
    # the pose is still placed from both: the same fit as without the gate
    assert (scored.fit.x, scored.fit.y, scored.fit.yaw) == pytest.approx(
        (result.fit.x, result.fit.y, result.fit.yaw)
    )


def test_a_vehicle_no_camera_sees_finely_enough_to_tell_its_front_gets_its_axis_only(rendered):
    cameras, images = rendered
    tractor = tractor_pose(TRACTOR[0] + 0.2, TRACTOR[1], TRACTOR[2] - 3.0, yaw_axis=True)
    finest = pixels_per_metre(tractor, [cameras[n] for n in CAMERAS])
    coarse_only = VehicleOutlineConfig(front_view_min_px_per_m=finest + 0.1)
    poses, _ = refine_vehicles([tractor], {"tractor"}, images, cameras, coarse_only)
    refined = poses[0]
    # placed and turned by the outline as before (within 5 cm and 1° of the renderer's truth),
    # its front not named: an axis in (−90°, 90°]
    assert refined.yaw_axis and refined.front_evidence is None and -90.0 < refined.yaw_deg <= 90.0
    assert math.hypot(refined.x - TRACTOR[0], refined.y - TRACTOR[1]) < 0.05
    assert abs(math.remainder(refined.yaw_deg - TRACTOR[2], 180.0)) < 1.0


def test_the_vehicle_fit_checks_its_settings():
    for field, value in (
        ("min_px_per_m", -1.0),
        ("max_fits_per_step", -1),
        ("budget_s", -0.1),
        ("small_min_inlier_fraction", 1.5),
        ("front_view_min_px_per_m", -1.0),
        ("front_margin_sigmas", -1.0),
    ):
        with pytest.raises(PatriotError, match=field):
            VehicleOutlineConfig(**{field: value})
