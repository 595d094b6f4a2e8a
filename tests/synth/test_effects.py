"""Camera effects and camera changes: scale keeps the SPEC 1 pixel geometry, jitter moves only the
camera that takes the picture, effects are reproducible from their generator."""

from __future__ import annotations

import json

import numpy as np
import pytest

from patriot.geometry.camera import load_cameras, project_points
from patriot.synth.cameras import jitter_camera, scale_camera
from patriot.synth.dataset import RenderOptions, render_scenario
from patriot.synth.effects import adjust_exposure, apply_effects, jpeg_round_trip, motion_blur, sensor_noise
from patriot.synth.scenario import Effects, load_scenario


def test_scaled_camera_maps_pixel_edges_not_centres(rig, rng):
    camera = rig[1]
    points = np.column_stack([rng.uniform(150, 300, 50), rng.uniform(-20, 30, 50), rng.uniform(0, 5, 50)])
    full, _ = project_points(camera, points)
    for scale in (0.5, 0.25, 1 / 3):
        small = scale_camera(camera, scale)
        assert (small.width, small.height) == (round(1920 * scale), round(1080 * scale))
        scaled, _ = project_points(small, points)
        np.testing.assert_allclose(scaled, scale * (full + 0.5) - 0.5, atol=1e-9)
    # the image's outer edge stays the outer edge: pixel (-0.5, -0.5) ↔ (-0.5, -0.5)
    half = scale_camera(camera, 0.5)
    assert half.K[0, 2] == pytest.approx(479.5) and half.K[1, 2] == pytest.approx(269.5)


def test_jitter_rotates_about_the_centre(rig):
    camera = rig[0]
    moved = jitter_camera(camera, 0.2, 0.002, np.random.default_rng(1))
    np.testing.assert_allclose(moved.center, camera.center, atol=1e-9)
    angle = np.degrees(np.arccos(np.clip((np.trace(moved.R @ camera.R.T) - 1) / 2, -1, 1)))
    assert 0.01 < angle < 1.0 and moved.K[0, 0] != camera.K[0, 0]
    assert jitter_camera(camera, 0.0, 0.0, np.random.default_rng(1)) is camera


def test_render_with_calibration_jitter_keeps_the_nominal_cameras_json(tmp_path, renderer):
    data = {
        "seed": 4,
        "effects": {"calibration_jitter_deg": 0.3, "noise": 2.0, "jpeg_quality": 80},
        "assets": [{"id": "AC1", "class": "fa18", "keyframes": [{"t": 0, "x": 250, "y": 10, "yaw_deg": 20}]}],
    }
    scenario = load_scenario(data)
    render_scenario(scenario, tmp_path / "out", RenderOptions(scale=0.25, cameras=["pano_2"], progress=False))
    written = load_cameras(tmp_path / "out" / "cameras.json")[0]
    nominal = scale_camera(scenario.cameras[1], 0.25)
    np.testing.assert_allclose(written.R, nominal.R)
    np.testing.assert_allclose(written.K, nominal.K)
    annotation = json.loads((tmp_path / "out" / "annotations.json").read_text())["annotations"][0]
    labelled = np.array(annotation["keypoints"]).reshape(17, 3)
    from patriot.assets import load_aircraft

    yaw = np.radians(20)
    rotation = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    points = load_aircraft("fa18").points_spread @ rotation.T + [250, 10, 0]
    nominal_pixels, _ = project_points(nominal, points)
    seen = labelled[:, 2] > 0
    offset = np.linalg.norm(labelled[seen, :2] - nominal_pixels[seen], axis=1)
    assert offset.min() > 0.05  # labels follow the image, i.e. the jittered camera, not cameras.json


def test_effects_are_reproducible_and_do_what_they_say():
    image = np.tile(np.linspace(0, 255, 64, dtype=np.uint8)[None, :, None], (48, 1, 3))
    effects = Effects(noise=3.0, motion_blur_px=4.0, exposure_ev=0.5, jpeg_quality=70)
    a = apply_effects(image, effects, np.random.default_rng(9))
    b = apply_effects(image, effects, np.random.default_rng(9))
    c = apply_effects(image, effects, np.random.default_rng(10))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert apply_effects(image, Effects(), np.random.default_rng(0)) is image
    brighter = adjust_exposure(image, 1.0)
    assert (brighter >= image).all() and brighter[0, 32, 0] > image[0, 32, 0]
    assert (np.diff(adjust_exposure(image, -1.0)[0, :, 0].astype(int)) >= 0).all()
    dot = np.zeros((21, 21, 3), np.uint8)
    dot[10, 10] = 255
    streak = motion_blur(dot, 7.0, 0.0)[..., 0]
    assert streak[10].sum() >= 240 and (streak[:9] == 0).all() and np.count_nonzero(streak[10]) >= 6
    noisy = sensor_noise(np.full((64, 64, 3), 128, np.uint8), 4.0, np.random.default_rng(0))
    assert 3.0 < noisy.std() < 5.0
    assert jpeg_round_trip(image, 30).shape == image.shape
