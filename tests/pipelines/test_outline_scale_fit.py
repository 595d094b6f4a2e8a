"""The outline fit's length and span scales (:class:`patriot.geometry.outline.ScalePrior`) on
rendered airframes, against the renderer's truth: a perturbed airframe's scales and pose come
back with the nominal mesh; a nominal airframe's scales stay at 1 and the refiner keeps its fit at
the model's scales."""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from patriot.data.rendered import RenderedDataset
from patriot.geometry.outline import OutlineModel, OutlineView, edge_gradients, fit_outline, mesh_edge_points
from patriot.pipelines.outline import OutlineConfig, OutlineRefiner, outline_model
from patriot.records import wrap_deg, wrap_rad
from patriot.synth.dataset import RenderOptions, render_scenario
from patriot.synth.meshes import asset_mesh
from patriot.synth.meshes.airframe import Airframe
from patriot.synth.scenario import load_scenario
from tests.egl import skip_without_egl

# one parked F/A-18, wings spread, seen by two of the island rig's cameras
SCENARIO = {
    "name": "scale-fit-test",
    "seed": 3,
    "rig": "island",
    "effects": {"noise": 2.0},
    "assets": [
        {
            "id": "AC201",
            "class": "fa18",
            "wings": "spread",
            "side_number": "201",
            "keyframes": [{"t": 0, "x": 276.0, "y": 22.0, "yaw_deg": -70}],
        }
    ],
}
CAMERAS = ["pano_2", "fixed_fwd"]
LENGTH, SPAN = 1.03, 0.965  # the perturbed airframe's part scales (3 %, 3.5 % off)


def _scene(tmp_path_factory, name: str, airframe: dict | None):
    """(cameras by name, BGR images by camera, the aircraft's true pose) of one rendered frame."""
    skip_without_egl()
    data = copy.deepcopy(SCENARIO)
    if airframe is not None:
        data["assets"][0]["airframe"] = airframe
    out = tmp_path_factory.mktemp(name) / "clip"
    options = RenderOptions(scale=0.5, cameras=CAMERAS, max_frames=1, progress=False)
    render_scenario(load_scenario(data), out, options)
    dataset = RenderedDataset(out)
    frame = dataset.frames()[0]
    images = {camera: cv2.imread(str(path)) for camera, path in frame.image_paths.items()}
    (truth,) = [a for a in frame.truth.assets if a.class_name == "fa18"]
    return dataset.camera_by_name, images, truth


@pytest.fixture(scope="module")
def perturbed(tmp_path_factory):
    airframe = {"length_scale": LENGTH, "span_scale": SPAN, "tail_scale": 1.0}
    return _scene(tmp_path_factory, "perturbed", airframe)


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    return _scene(tmp_path_factory, "nominal", None)


def _scale_fit(scene, prior_sigma: float = 0.02):
    """The nominal mesh's fit with its scales, from the truth pushed 0.1 m and 0.4°."""
    cameras, images, truth = scene
    views = [
        OutlineView(cameras[name], edge_gradients(images[name]))
        for name in OutlineRefiner.views_of(truth, images, cameras)
    ]
    assert len(views) == 2  # both cameras see the aircraft
    start = (truth.x + 0.1, truth.y - 0.1, math.radians(truth.yaw_deg + 0.4))
    prior = OutlineConfig(scale_prior_sigma=prior_sigma).scale_prior()
    fit = fit_outline(outline_model("fa18", "spread"), start, views, scale_prior=prior)
    assert fit is not None
    return fit


def _pushed(truth):
    """The true pose pushed 0.1 m and 0.4°: a keypoint solve's start."""
    return replace(truth, x=truth.x + 0.1, y=truth.y - 0.1, yaw_deg=truth.yaw_deg + 0.4)


def _errors(x: float, y: float, yaw_deg: float, truth) -> tuple[float, float]:
    return math.hypot(x - truth.x, y - truth.y), abs(wrap_deg(yaw_deg - truth.yaw_deg))


def test_the_scale_fit_recovers_a_perturbed_airframes_scales_and_pose(perturbed):
    """The renderer drew the airframe 3 % long and 3.5 % narrow; the nominal mesh's fit finds both
    within 0.5 % (under a tenth of a pixel at the aircraft's few hundred pixels here, the edge
    search's sub-pixel precision), and its pose within 3 cm and 0.15° of the fit of the mesh the
    renderer drew (the pose this mesh and these images give; that fit, like the nominal airframe's
    own in the nominal scene, sits about 0.15 m from the truth along the view), so within 0.25 m
    and 0.2° of the truth, where the fit with the scales held is a degree off."""
    cameras, images, truth = perturbed
    assert truth.airframe["length_scale"] == LENGTH and truth.airframe["span_scale"] == SPAN
    fit = _scale_fit(perturbed)
    assert fit.length_scale == pytest.approx(LENGTH, abs=0.005)
    assert fit.span_scale == pytest.approx(SPAN, abs=0.005)
    views = [
        OutlineView(cameras[name], edge_gradients(images[name]))
        for name in OutlineRefiner.views_of(truth, images, cameras)
    ]
    start = (truth.x + 0.1, truth.y - 0.1, math.radians(truth.yaw_deg + 0.4))
    drawn = Airframe(LENGTH, SPAN, 1.0)
    triangles = asset_mesh("fa18", "spread", "201", drawn).positions.astype(float).reshape(-1, 3, 3)
    own = fit_outline(OutlineModel(triangles, mesh_edge_points(triangles)), start, views)
    assert math.hypot(fit.x - own.x, fit.y - own.y) < 0.03
    assert abs(math.degrees(wrap_rad(fit.yaw - own.yaw))) < 0.15
    distance, turn = _errors(fit.x, fit.y, math.degrees(fit.yaw), truth)
    assert distance < 0.25 and turn < 0.2
    held = fit_outline(outline_model("fa18", "spread"), start, views)
    assert _errors(held.x, held.y, math.degrees(held.yaw), truth)[1] > 0.5
    sigma = np.sqrt(np.diag(fit.scale_covariance))
    assert np.all(np.isfinite(sigma)) and np.all(sigma < 0.005)


def test_the_scale_fit_leaves_a_nominal_airframe_at_scale_1(nominal):
    """On the nominal airframe the scales stay within 1.2 % of 1: the edges of thin parts (wing
    tips, fins a pixel or two wide at this size) blur inward, which reads as up to a percent of
    span; under the refiner's ``min_scale_departure`` (1.5 %)."""
    fit = _scale_fit(nominal)
    assert abs(fit.length_scale - 1.0) < 0.012
    assert abs(fit.span_scale - 1.0) < 0.012
    assert OutlineConfig().min_scale_departure > 0.012


def test_the_refiner_keeps_a_nominal_airframes_fit_at_the_models_scales(nominal):
    """The scale fit's departure is under ``min_scale_departure``: the refined pose is exactly the
    one the refiner gives with the scales held."""
    cameras, images, truth = nominal
    start = [_pushed(truth)]
    scaled = OutlineRefiner(OutlineConfig(workers=1))(start, images, cameras)
    held = OutlineRefiner(OutlineConfig(workers=1, scale_prior_sigma=None))(start, images, cameras)
    assert scaled[0].outline_px is not None and scaled[0].outline_scales is None
    assert (scaled[0].x, scaled[0].y, scaled[0].yaw_deg) == (held[0].x, held[0].y, held[0].yaw_deg)
    np.testing.assert_array_equal(scaled[0].covariance, held[0].covariance)


def test_the_refiner_takes_the_scale_fit_on_a_perturbed_airframe(perturbed):
    """With the scales held the nominal mesh's fit is pulled off the truth by the airframe's
    3–3.5 % (the outline's far ends sit a pixel off); with them fitted the refined heading is
    nearer the truth and within 0.2°."""
    cameras, images, truth = perturbed
    start = [_pushed(truth)]
    scaled = OutlineRefiner(OutlineConfig(workers=1))(start, images, cameras)[0]
    held = OutlineRefiner(OutlineConfig(workers=1, scale_prior_sigma=None))(start, images, cameras)[0]
    assert scaled.outline_px is not None and held.outline_px is not None
    scaled_turn = _errors(scaled.x, scaled.y, scaled.yaw_deg, truth)[1]
    held_turn = _errors(held.x, held.y, held.yaw_deg, truth)[1]
    assert scaled_turn < 0.2
    assert scaled_turn < held_turn
    assert scaled.outline_scales == pytest.approx((LENGTH, SPAN), abs=0.005)
    assert held.outline_scales is None
