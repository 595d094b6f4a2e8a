"""solve_keypoint_sets: the batched deck solver gives the scipy reference's poses, per camera and fused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from patriot.assets import load_aircraft
from patriot.geometry.deck_pose_batch import solve_deck_poses_scipy
from patriot.geometry.pose import observe_keypoints
from patriot.pipelines.solving import solve_keypoint_sets
from patriot.records import Keypoints


def keypoint_sets(rig, rng, aircraft: int = 8) -> list[Keypoints]:
    """Keypoints of aircraft 20 m apart, in every camera that sees at least 8 of their keypoints."""
    sets = []
    for index in range(aircraft):
        class_name = ["fa18", "e2", "mh60"][index % 3]
        model = load_aircraft(class_name).points(["spread", "folded"][index % 2])
        x, y, yaw = 60.0 + 25.0 * index, float(rng.uniform(-20, 30)), float(rng.uniform(-math.pi, math.pi))
        for o in observe_keypoints(rig, model, x, y, yaw, noise_px=0.8, rng=rng, min_visible=8):
            sets.append(
                Keypoints(o.camera.name, class_name, np.nan_to_num(o.pixels), o.weights, f"AC{index}")
            )
    return sets


def test_batched_and_scipy_paths_give_the_same_poses(rig, rng):
    sets = keypoint_sets(rig, rng)
    cameras = {c.name: c for c in rig}
    batched = solve_keypoint_sets(sets, cameras)
    reference = solve_keypoint_sets(sets, cameras, solve_deck=solve_deck_poses_scipy)
    assert len(batched[0]) >= 6 and any("cameras" in p.extra for p in batched[0])  # joint solves ran
    for mine_list, theirs_list in zip(batched, reference, strict=True):
        assert len(mine_list) == len(theirs_list)
        for mine, theirs in zip(mine_list, theirs_list, strict=True):
            assert {**mine.extra, "rms_px": 0} == {**theirs.extra, "rms_px": 0}  # wings, camera(s)
            assert mine.extra.get("rms_px", 0) == pytest.approx(theirs.extra.get("rms_px", 0), abs=2e-3)
            assert abs(mine.x - theirs.x) <= 1e-4 and abs(mine.y - theirs.y) <= 1e-4
            assert abs(mine.yaw_deg - theirs.yaw_deg) <= math.degrees(1e-5)


def test_pnp_svd_path_does_not_use_the_deck_solver(rig, rng):
    def no_deck(problems):
        raise AssertionError("pnp-svd must not call the deck solver")

    fused, camera_poses = solve_keypoint_sets(
        keypoint_sets(rig, rng, 3), {c.name: c for c in rig}, "pnp-svd", solve_deck=no_deck
    )
    assert fused and camera_poses


def test_one_camera_cropping_an_aircraft_twice_gives_one_aircraft(rig, rng):
    """A second, worse keypoint set of the same aircraft from the same camera (two detector boxes)
    is dropped instead of becoming a false asset; other cameras' views still fuse with the first."""
    sets = keypoint_sets(rig, rng, 2)
    cameras = {c.name: c for c in rig}
    clean_fused, clean_camera = solve_keypoint_sets(sets, cameras)
    first = sets[0]
    twin = Keypoints(
        first.camera,
        first.class_name,
        first.xy + rng.normal(0, 3.0, first.xy.shape),
        first.confidence,
        "twin",
    )
    fused, camera_poses = solve_keypoint_sets([*sets, twin], cameras)
    assert len(fused) == len(clean_fused) == 2
    assert len(camera_poses) == len(clean_camera)
    for mine, clean in zip(fused, clean_fused, strict=True):  # the sharper set was kept
        assert abs(mine.x - clean.x) < 1e-6 and abs(mine.y - clean.y) < 1e-6
    # with the suppression off (a radius below the twins' distance), the twin is a third asset
    assert len(solve_keypoint_sets([*sets, twin], cameras, duplicate_m=1e-6)[0]) == 3
