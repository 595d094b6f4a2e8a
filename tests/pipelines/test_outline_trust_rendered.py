"""How much of the outline fit a pose takes, on the renderer's own images against its truth: the
keypoint pose (the true keypoints with a network's pixel noise, solved by the deck solver, with
its own covariance) and the outline fit are combined by their information."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from patriot.assets import load_aircraft
from patriot.cli import main
from patriot.data.rendered import RenderedDataset
from patriot.geometry.pose import observe_keypoints
from patriot.pipelines.outline import OutlineConfig, OutlineRefiner
from patriot.pipelines.solving import solve_keypoint_sets
from patriot.records import DeckPose, Keypoints, wrap_deg
from tests.egl import skip_without_egl

# HRNet's keypoints at the suites' 960×540 frames lie about 2 px from their true pixels (the
# deck solve's reprojection RMS on the validation suite's aircraft: 1.6–2.2 px).
KEYPOINT_NOISE_PX = 2.0
# A folded F/A-18 parked on the starboard side abaft the island (the validation suite's
# val-types-aft), seen by pano_4 alone, small and with its nose cut by the image's left edge.
FAR_SCENARIO = {
    "name": "far-folded",
    "fps": 5,
    "seed": 109,
    "environment": {"sun_elevation_deg": 45, "sun_azimuth_deg": 20, "overcast": 0.3, "haze": 0.1},
    "rig": "island",
    "assets": [
        {
            "id": "AC262",
            "class": "fa18",
            "wings": "folded",
            "side_number": "262",
            "paint": "light-grey",
            "keyframes": [{"t": 0, "x": 70, "y": 12, "yaw_deg": 180}],
        }
    ],
}
NO_FUSION = OutlineConfig(workers=1, keypoint_covariance_inflation=None)


def keypoint_pose(truth: DeckPose, cameras: dict, seed: int) -> DeckPose:
    """The deck solver's pose of ``truth`` from its true keypoints in ``cameras`` with
    :data:`KEYPOINT_NOISE_PX` (at 960 px wide, scaled with the images) of seeded Gaussian noise
    (keypoints outside an image are not seen)."""
    model = load_aircraft(truth.class_name).points(truth.wings)
    rng = np.random.default_rng(seed)
    width = next(iter(cameras.values())).width
    observed = observe_keypoints(
        list(cameras.values()),
        model,
        truth.x,
        truth.y,
        math.radians(truth.yaw_deg),
        noise_px=KEYPOINT_NOISE_PX * width / 960,
        rng=rng,
        min_visible=6,
    )
    sets = [
        Keypoints(o.camera.name, truth.class_name, np.nan_to_num(o.pixels), o.weights, truth.id)
        for o in observed
    ]
    (pose,) = solve_keypoint_sets(sets, cameras, "deck")[0]
    return replace(pose, id=truth.id)


def errors(pose: DeckPose, truth: DeckPose) -> tuple[float, float]:
    """(distance m, |yaw error| deg) of ``pose`` from ``truth``."""
    return math.hypot(pose.x - truth.x, pose.y - truth.y), abs(wrap_deg(pose.yaw_deg - truth.yaw_deg))


@pytest.fixture(scope="module")
def far_view(tmp_path_factory):
    """(cameras, images, truth) of :data:`FAR_SCENARIO`'s one frame at 960×540 in pano_4."""
    root = tmp_path_factory.mktemp("far")
    scenario = root / "far.json"
    scenario.write_text(json.dumps(FAR_SCENARIO))
    out = root / "clip"
    skip_without_egl()
    argv = ["render", str(scenario), "--out", str(out), "--scale", "0.5", "--max-frames", "1"]
    assert main([*argv, "--cameras", "pano_4", "--quiet"]) == 0
    dataset = RenderedDataset(out)
    frame = dataset.frames()[0]
    images = {name: cv2.imread(str(path)) for name, path in frame.image_paths.items()}
    (truth,) = frame.truth.assets
    return dataset.camera_by_name, images, truth


def test_in_a_single_far_view_the_keypoints_hold_the_yaw_the_outline_misses(far_view):
    """The outline fit alone settles half a degree off (0.45–0.6° from starts near the truth), at
    the edge of the spec, while the keypoint pose is a fifth of a degree off on the other side;
    the outline pins the yaw no better than the keypoints do (σ within a factor of 2), so the pose
    takes part of each: between the two, nearer the truth than the fit and in spec. The less the
    keypoints' covariance is inflated, the more of their yaw it takes."""
    cameras, images, truth = far_view
    given = keypoint_pose(truth, cameras, seed=0)
    (alone,) = OutlineRefiner(NO_FUSION)([given], images, cameras)
    fit_m, fit_deg = errors(alone, truth)
    given_m, given_deg = errors(given, truth)
    assert alone.outline_px is not None and fit_m < 0.15 and given_m < 0.15
    assert fit_deg > 0.4 and given_deg < fit_deg - 0.2  # the renderer's truth: the keypoints are better
    assert 0.5 < math.sqrt(alone.covariance[2, 2] / given.covariance[2, 2]) < 2.0
    fit_turn = wrap_deg(alone.yaw_deg - given.yaw_deg)
    shares = []
    for inflation in (OutlineConfig().keypoint_covariance_inflation, 1.0):
        config = OutlineConfig(workers=1, keypoint_covariance_inflation=inflation)
        (fused,) = OutlineRefiner(config)([given], images, cameras)
        fused_m, fused_deg = errors(fused, truth)
        turn = wrap_deg(fused.yaw_deg - given.yaw_deg)
        assert 0.0 < turn / fit_turn < 0.95  # between the keypoints' yaw and the fit's
        assert fused_deg < 0.5 and fused_deg < fit_deg - 0.05 and fused_m < 0.15
        assert fused.covariance[2, 2] < min(alone.covariance[2, 2], given.covariance[2, 2])
        shares.append(fused.outline_share)
    assert 0.3 < shares[1] < shares[0] < 0.95  # σ 2× → the share from about 0.65 to 0.88


def test_a_well_seen_aircraft_takes_the_outlines_pose(outline_scene):
    """The built-in scenario's AC101, seen large by pano_2 and fixed_fwd (at 480×270): its outline
    pins the yaw about three times tighter than its keypoints (σ 0.23° against 0.75°), and the
    pose is the fit's to a twentieth of a degree and a few centimetres, its yaw error under half
    the keypoint pose's."""
    cameras, images, truth = outline_scene
    true = {p.id: p for p in truth}["AC101"]
    given = keypoint_pose(true, cameras, seed=0)
    (alone,) = OutlineRefiner(NO_FUSION)([given], images, cameras)
    (fused,) = OutlineRefiner(OutlineConfig(workers=1))([given], images, cameras)
    assert fused.outline_share > 0.85
    assert abs(wrap_deg(fused.yaw_deg - alone.yaw_deg)) < 0.1
    assert math.hypot(fused.x - alone.x, fused.y - alone.y) < 0.03
    fused_m, fused_deg = errors(fused, true)
    _, given_deg = errors(given, true)
    assert fused_deg < 0.5 * given_deg and fused_deg < 0.3
    assert fused_m < 0.15
