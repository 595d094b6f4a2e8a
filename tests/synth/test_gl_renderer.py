"""The OpenGL renderer projects exactly like patriot.geometry.camera (SPEC 1 pixel convention).

References: pixel centres inside the projected polygon (matplotlib's point-in-polygon on
project_points), ray/deck intersections (pixel_rays), marker centroids against project_points, and
a ray/box test for the island's occlusion.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path

from patriot.assets import load_aircraft
from patriot.geometry.camera import Camera, look_at_rotation, pixel_rays, project_points
from patriot.synth.meshes.primitives import PLAIN, concat, triangles
from patriot.synth.scenario import Environment, Keyframe, ScenarioAsset
from patriot.synth.scene import FIRST_ASSET_ID, ID_ISLAND, ID_SHIP, Instance, Scene, build_scene
from patriot.synth.visibility import OCCLUDED, VISIBLE, keypoint_labels

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def make_camera(position, target, width=200, height=150, fx=230.0, fy=210.0, skew=0.0, dist=None) -> Camera:
    position = np.asarray(position, dtype=float)
    R = look_at_rotation(position, np.asarray(target, dtype=float))
    K = np.array([[fx, skew, width / 2 - 3.3], [0.0, fy, height / 2 + 2.1], [0.0, 0.0, 1.0]])
    return Camera("test", width, height, K, np.zeros(5) if dist is None else dist, R, -R @ position)


def octahedron(center, radius):
    c = np.asarray(center, dtype=float)
    axes = np.eye(3) * radius
    faces = []
    for sx in (1, -1):
        for sy in (1, -1):
            for sz in (1, -1):
                faces.append([c + sx * axes[0], c + sy * axes[1], c + sz * axes[2]])
    return triangles(np.array(faces), (1.0, 1.0, 1.0), PLAIN)


def test_rasterized_quad_covers_exactly_the_pixel_centres_inside_its_projection(renderer):
    corners = np.array([[50.0, -3.0, 0.5], [50.0, 4.0, 0.7], [50.5, 3.0, 5.2], [49.5, -2.5, 4.5]])
    quad = triangles(np.array([corners[[0, 1, 2]], corners[[0, 2, 3]]]), (1, 1, 1), PLAIN)
    renderer.register_mesh(("test", "quad"), quad)
    camera = make_camera((20.0, 1.0, 3.0), (50.0, 0.5, 2.6), skew=4.0)
    renderer.prepare(Scene(Environment(), [Instance(("test", "quad"), np.eye(4), FIRST_ASSET_ID)]))
    covered = renderer.render(camera).instance_id == FIRST_ASSET_ID

    polygon, depth = project_points(camera, corners)
    assert (depth > 0).all()
    us, vs = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
    centres = np.column_stack([us.ravel(), vs.ravel()]).astype(float)
    inside = Path(polygon).contains_points(centres).reshape(covered.shape)
    # pixels whose centre lies within 0.01 px of an edge may go either way (tie-breaking rules)
    edges = np.stack([polygon, np.roll(polygon, -1, axis=0)], axis=1)
    near_edge = np.zeros(len(centres), dtype=bool)
    for a, b in edges:
        d = b - a
        s = np.clip(((centres - a) @ d) / (d @ d), 0, 1)
        near_edge |= np.linalg.norm(centres - (a + s[:, None] * d), axis=1) < 0.01
    near_edge = near_edge.reshape(covered.shape)
    assert inside.sum() > 500
    assert np.array_equal(covered[~near_edge], inside[~near_edge])
    # the check can fail: half a pixel off (OpenGL's own pixel-centre convention) would not pass
    shifted = Path(polygon + 0.5).contains_points(centres).reshape(covered.shape)
    assert (covered != shifted).sum() > 50


def test_rendered_depth_is_the_camera_z_of_the_deck_point_seen(renderer):
    camera = make_camera((120.0, -20.0, 25.0), (160.0, 5.0, 0.0), skew=2.0)
    renderer.prepare(Scene(Environment(), [Instance(("deck",), np.eye(4), ID_SHIP)]))
    output = renderer.render(camera)
    rows, cols = np.nonzero(output.instance_id == ID_SHIP)
    assert len(rows) > 10_000
    pixels = np.column_stack([cols, rows]).astype(float)

    def deck_depth(pixels):
        origin, directions = pixel_rays(camera, pixels)
        points = origin + directions * (-origin[2] / directions[:, 2])[:, None]
        return (points @ camera.R.T + camera.t)[:, 2]

    expected = deck_depth(pixels)
    error = np.abs(output.depth[rows, cols] - expected) / expected
    assert error.max() < 2e-5
    shifted_error = np.abs(output.depth[rows, cols] - deck_depth(pixels + 0.5)) / expected
    assert np.median(shifted_error) > 20 * error.max()


@pytest.mark.parametrize("with_distortion", [False, True])
def test_keypoint_markers_render_where_the_camera_model_projects_them(renderer, with_distortion):
    """A small marker on every F/A-18 keypoint lands within 0.5 px of project_points (SPEC 1)."""
    model = load_aircraft("fa18")
    pose = np.array(
        [
            [np.cos(0.4), -np.sin(0.4), 0, 230.0],
            [np.sin(0.4), np.cos(0.4), 0, 8.0],
            [0, 0, 1, 0],
            [0, 0, 0, 1],
        ]
    )
    keypoints = model.points_spread @ pose[:3, :3].T + pose[:3, 3]
    dist = np.array([-0.12, 0.03, 0.001, -0.0008, 0.0]) if with_distortion else None
    camera = make_camera((192.0, -27.0, 31.0), (230.0, 8.0, 1.5), 480, 360, 825.0, 825.0, dist=dist)
    errors = []
    for k, point in enumerate(keypoints):
        renderer.register_mesh(("test", "marker"), concat([octahedron(point, 0.4)]))
        renderer.prepare(Scene(Environment(), [Instance(("test", "marker"), np.eye(4), FIRST_ASSET_ID + k)]))
        rows, cols = np.nonzero(renderer.render(camera).instance_id == FIRST_ASSET_ID + k)
        assert len(rows) >= 10, model.keypoint_names[k]
        projected, _ = project_points(camera, point[None])
        errors.append(np.hypot(cols.mean() - projected[0, 0], rows.mean() - projected[0, 1]))
    assert max(errors) < 0.5, dict(zip(model.keypoint_names, np.round(errors, 3), strict=True))


def _ray_hits_box(origin, points, lo, hi):
    """(n,) bool: the segments origin → points pass through the axis-aligned box [lo, hi] (slab test)."""
    d = points - origin
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - origin) / d, (hi - origin) / d
    t_near = np.nanmax(np.minimum(t1, t2), axis=1)
    t_far = np.nanmin(np.maximum(t1, t2), axis=1)
    return (t_near <= t_far) & (t_far > 0) & (t_near < 1)


def test_island_occludes_the_keypoints_behind_it(renderer, deck):
    """An aircraft half behind the island, seen from the deck: v = 1 wherever the ray meets the island."""
    asset = ScenarioAsset("AC", "fa18", (Keyframe(0.0, 228.0, -13.0, 20.0),))
    x, y, yaw = asset.pose_at(0.0)
    from patriot.records import DeckPose

    scene = build_scene([asset], [DeckPose("AC", "fa18", x, y, yaw)], Environment())
    camera = make_camera((150.0, -28.0, 8.0), (228.0, -20.0, 2.0), 320, 200, 330.0, 330.0)
    renderer.prepare(scene)
    output = renderer.render(camera)
    assert (output.instance_id == ID_ISLAND).sum() > 1000
    c, s = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
    keypoints = load_aircraft("fa18").points_spread @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + [
        x,
        y,
        0,
    ]
    _, visibility = keypoint_labels(camera, keypoints, output.depth)
    footprint = deck.island_footprint
    lo = np.array([*footprint.min(axis=0), 0.0])
    hi = np.array([*footprint.max(axis=0), deck.island_height])
    behind_island = _ray_hits_box(camera.center, keypoints, lo, hi)
    assert 3 <= behind_island.sum() <= 14  # partly hidden: the test sees both cases
    assert (visibility[behind_island] == OCCLUDED).all()
    assert (visibility[~behind_island] == VISIBLE).sum() >= 3
