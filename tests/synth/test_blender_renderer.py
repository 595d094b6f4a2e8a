"""The Blender back end: its camera conversion (no bpy needed) and, with bpy, the same geometry as GL.

References: patriot.geometry.camera.project_points for the camera math; the OpenGL renderer's id and
depth images and FrameLabeller's keypoint labels from them, for the same Scene through both back ends.
"""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from patriot.cli import main
from patriot.geometry.camera import Camera, look_at_rotation, project_points
from patriot.records import DeckPose
from patriot.synth.blender_camera import blender_camera, pinhole_remap, project_blender
from patriot.synth.blender_renderer import bpy_available
from patriot.synth.labeller import FrameLabeller
from patriot.synth.meshes.airframe import Airframe
from patriot.synth.scenario import Effects, Environment, Keyframe, ScenarioAsset
from patriot.synth.scene import FIRST_ASSET_ID
from tests.blender import require_bpy

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
HAS_BPY = bpy_available()


def make_camera(width=96, height=54, fx=86.0, fy=90.0, cx_offset=1.3, cy_offset=-0.7, skew=0.0, dist=None):
    """A camera on the deck edge looking at (250, 10, 1.5), principal point off the image centre."""
    position, target = np.array([232.0, -6.0, 9.0]), np.array([250.0, 10.0, 1.5])
    R = look_at_rotation(position, target)
    K = np.array(
        [[fx, skew, (width - 1) / 2 + cx_offset], [0.0, fy, (height - 1) / 2 + cy_offset], [0.0, 0.0, 1.0]]
    )
    return Camera(
        "test", width, height, K, np.zeros(5) if dist is None else np.asarray(dist), R, -R @ position
    )


@pytest.mark.parametrize(
    ("width", "height", "fx", "fy", "cx_offset", "cy_offset"),
    [
        (96, 54, 86.0, 90.0, 1.3, -0.7),
        (1920, 1080, 2156.2, 2156.2, 0.0, 0.0),
        (64, 80, 120.0, 70.0, -9.0, 12.5),
    ],
)
def test_blender_camera_projects_like_project_points(rng, width, height, fx, fy, cx_offset, cy_offset):
    camera = make_camera(width, height, fx, fy, cx_offset, cy_offset)
    points = np.array([250.0, 10.0, 1.5]) + rng.uniform(-15, 15, size=(50, 3))
    expected, expected_depth = project_points(camera, points)
    params = blender_camera(camera)
    assert min(params.pixel_aspect_x, params.pixel_aspect_y) == 1.0  # Blender's range is [1, 200]
    pixels, depth = project_blender(params, points)
    np.testing.assert_allclose(depth, expected_depth, rtol=1e-12)
    np.testing.assert_allclose(pixels, expected, atol=1e-9)


def test_blender_camera_refuses_skew_and_distortion():
    with pytest.raises(ValueError, match="skew"):
        blender_camera(make_camera(skew=2.0))
    with pytest.raises(ValueError, match="distortion"):
        blender_camera(make_camera(dist=[0.1, 0, 0, 0, 0]))


def test_pinhole_remap_maps_each_pixel_to_where_the_pinhole_sees_its_ray(rng):
    camera = make_camera(skew=3.0, dist=[-0.12, 0.03, 0.002, -0.001, 0.0])
    pinhole, map_x, map_y = pinhole_remap(camera)
    assert pinhole.K[0, 1] == 0 and not np.any(pinhole.dist)
    points = np.array([250.0, 10.0, 1.5]) + rng.uniform(-3, 3, size=(40, 3))
    distorted, _ = project_points(camera, points)
    seen, _ = project_points(pinhole, points)
    # the map at the pixel nearest each point, moved by the local slope of the map to the point
    u, v = np.rint(distorted).astype(int).T
    inside = (u >= 1) & (v >= 1) & (u < camera.width - 1) & (v < camera.height - 1)
    du, dv = (distorted - np.column_stack([u, v])).T
    for grid, column in ((map_x, 0), (map_y, 1)):
        value = (
            grid[v, u]
            + du * (grid[v, u + 1] - grid[v, u - 1]) / 2
            + dv * (grid[v + 1, u] - grid[v - 1, u]) / 2
        )
        np.testing.assert_allclose(value[inside], seen[inside, column], atol=0.05)


def test_render_with_blender_without_bpy_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "bpy", None)  # makes `import bpy` raise ImportError
    scenario = tmp_path / "one.json"
    scenario.write_text(json.dumps({"name": "one", "fps": 1, "duration_s": 0, "assets": []}))
    out = tmp_path / "out"
    assert main(["render", str(scenario), "--out", str(out), "--renderer", "blender", "--quiet"]) == 2
    # (a one-line warning that the scenario has no assets comes first)
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("patriot render: error:") and "pip install" in err and "bpy==4.5.15" in err
    assert len(err.splitlines()) == 1
    assert not out.exists() and not list(tmp_path.glob(".out*"))


# ------------------------------------------------------------------------------------------ with bpy


@pytest.fixture
def blender():
    """A Blender renderer for one test (bpy has one session per process, so no sharing)."""
    require_bpy()
    from patriot.synth.blender_renderer import BlenderRenderer

    with BlenderRenderer(samples=8) as renderer:
        yield renderer


def label_one_aircraft(renderer, camera, x, yaw_deg, airframe=None):
    asset = ScenarioAsset("AC1", "fa18", (Keyframe(0, x, 10, yaw_deg),), side_number="101", airframe=airframe)
    pose = DeckPose("AC1", "fa18", x, 10, yaw_deg, 1.0)
    rngs = [np.random.default_rng(0)]
    (view,) = FrameLabeller(renderer).render(
        [asset], [pose], Environment(), [camera], Effects(), rngs, keep_render=True
    )
    return view


# the second case also moves the aircraft: a second prepare() must not leave the first scene behind,
@pytest.mark.parametrize(
    ("distorted", "x", "yaw_deg"),
    [(False, 250.0, -30.0), (True, 251.0, -42.0)],
    ids=["pinhole", "skew+distortion"],
)
def test_blender_and_gl_render_the_same_geometry_and_labels(blender, renderer, distorted, x, yaw_deg):
    camera = make_camera(skew=3.0, dist=[-0.12, 0.03, 0.002, -0.001, 0.0]) if distorted else make_camera()
    blender.exact_passes = distorted  # and the second case takes depth and ids from a centre pass
    if distorted:
        label_one_aircraft(blender, camera, 250.0, -30.0)  # a first scene, for the second to replace
    gl = label_one_aircraft(renderer, camera, x, yaw_deg)
    bl = label_one_aircraft(blender, camera, x, yaw_deg)
    assert bl.render.color.shape == (54, 96, 3) and bl.render.color.dtype == np.uint8
    assert bl.render.depth.dtype == np.float32 and bl.render.instance_id.dtype == np.int32
    for instance_id in (1, 2, FIRST_ASSET_ID):  # sea, ship, the aircraft (no sky in this view)
        a, b = gl.render.instance_id == instance_id, bl.render.instance_id == instance_id
        assert a.sum() > 100
        assert (a & b).sum() / (a | b).sum() > 0.9, instance_id
    shared = np.isfinite(gl.render.depth) & (gl.render.instance_id == bl.render.instance_id)
    relative = np.abs(bl.render.depth[shared] / gl.render.depth[shared] - 1)
    assert np.quantile(relative, 0.99) < 0.01
    assert np.array_equal(np.isinf(gl.render.depth), gl.render.instance_id == 0)
    assert np.array_equal(np.isinf(bl.render.depth), bl.render.instance_id == 0)
    (gl_label,), (bl_label,) = gl.labels, bl.labels
    gl_kp, bl_kp = np.reshape(gl_label.keypoints, (17, 3)), np.reshape(bl_label.keypoints, (17, 3))
    np.testing.assert_array_equal(bl_kp[:, 2], gl_kp[:, 2])  # visibility
    np.testing.assert_allclose(bl_kp[:, :2], gl_kp[:, :2])  # pixels (the same projection)
    assert {1.0, 2.0} <= set(gl_kp[:, 2])  # the view has both occluded and visible keypoints
    assert abs(bl_label.area - gl_label.area) <= 0.05 * gl_label.area
    gl_box, bl_box = gl_label.box, bl_label.box
    assert max(abs(gl_box.x0 - bl_box.x0), abs(gl_box.y1 - bl_box.y1), abs(gl_box.x1 - bl_box.x1)) <= 1.0
    # the aircraft is lit: its pixels are neither black nor blown out
    plane = bl.render.color[bl.render.instance_id == FIRST_ASSET_ID].mean(axis=0)
    assert 40 < plane.mean() < 240


def test_blender_draws_the_perturbed_airframe_gl_draws(blender, renderer):
    """Both back ends take an aircraft's mesh from its mesh key, airframe included: the same
    silhouette and keypoints, and not the nominal one's."""
    camera = make_camera()
    airframe = Airframe(1.15, 1.15, 1.1, ("wing_tanks", "centre_tank"), True, True, True)
    nominal = label_one_aircraft(renderer, camera, 250.0, -30.0)
    gl = label_one_aircraft(renderer, camera, 250.0, -30.0, airframe)
    bl = label_one_aircraft(blender, camera, 250.0, -30.0, airframe)

    def iou(a, b):
        a, b = a.render.instance_id == FIRST_ASSET_ID, b.render.instance_id == FIRST_ASSET_ID
        return (a & b).sum() / (a | b).sum()

    assert iou(gl, bl) > 0.9
    assert iou(gl, nominal) < iou(gl, bl) - 0.05  # the airframe changes the silhouette visibly
    np.testing.assert_allclose(bl.labels[0].keypoints, gl.labels[0].keypoints)


def test_only_one_blender_renderer_at_a_time(blender):
    from patriot.errors import PatriotError
    from patriot.synth.blender_renderer import BlenderRenderer

    with pytest.raises(PatriotError, match="one BlenderRenderer at a time"):
        BlenderRenderer()
    blender.release()
    BlenderRenderer().release()  # free again


def test_render_scenario_with_blender_writes_the_labels_gl_writes(renderer, tmp_path):
    """The built-in scenario's first frame through pano_2 at 192×108, end to end through the CLI."""
    from patriot.io import read_json

    require_bpy()

    datasets = {}
    for name in ("gl", "blender"):
        out = tmp_path / name
        args = ["render", "two-aircraft-occlusion", "--out", str(out), "--renderer", name]
        assert main([*args, "--max-frames", "1", "--cameras", "pano_2", "--scale", "0.1", "--quiet"]) == 0
        datasets[name] = read_json(out / "annotations.json")
    gl, bl = datasets["gl"], datasets["blender"]
    assert (gl["info"]["renderer"], bl["info"]["renderer"]) == ("gl", "blender")
    assert [a["asset_id"] for a in bl["annotations"]] == [a["asset_id"] for a in gl["annotations"]]
    assert any(a["num_keypoints"] > 0 for a in gl["annotations"])
    for a, b in zip(gl["annotations"], bl["annotations"], strict=True):
        np.testing.assert_allclose(b["bbox"], a["bbox"], atol=1.0)
        np.testing.assert_array_equal(b["keypoints"], a["keypoints"])
