"""Procedural meshes: keypoints are vertices, sizes match the keypoint files, triangulation is exact."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path

from patriot.assets import load_aircraft
from patriot.synth.meshes import asset_mesh
from patriot.synth.meshes.primitives import plate, triangulate_polygon


@pytest.mark.parametrize("class_name", ["fa18", "e2", "mh60"])
@pytest.mark.parametrize("wings", ["spread", "folded"])
def test_every_keypoint_is_a_vertex_of_the_mesh(class_name, wings):
    model = load_aircraft(class_name)
    vertices = asset_mesh(class_name, wings).positions.astype(float)
    distance = np.linalg.norm(vertices[None] - model.points(wings)[:, None], axis=2).min(axis=1)
    assert distance.max() < 1e-5, dict(zip(model.keypoint_names, distance.round(4), strict=True))


@pytest.mark.parametrize("class_name", ["fa18", "e2", "mh60"])
def test_spread_mesh_fills_the_documented_bounding_box(class_name):
    """Length, span, height of the mesh match the file (the reference point is the box centre)."""
    model = load_aircraft(class_name)
    vertices = asset_mesh(class_name, "spread").positions
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    np.testing.assert_allclose(hi[:2] - lo[:2], [model.length, model.span], atol=0.02)
    np.testing.assert_allclose((hi[:2] + lo[:2]) / 2, [0.0, 0.0], atol=0.02)
    assert lo[2] == pytest.approx(0.0, abs=1e-6) and hi[2] == pytest.approx(model.height, abs=0.05)


def test_side_numbers_add_geometry_without_moving_keypoints():
    plain, numbered = asset_mesh("fa18", "spread"), asset_mesh("fa18", "spread", "104")
    assert numbered.n_triangles > plain.n_triangles
    np.testing.assert_array_equal(numbered.positions[: 3 * 10], plain.positions[: 3 * 10])


def test_ear_clipping_covers_a_concave_polygon_exactly(rng):
    polygon = np.array([[0, 0], [10, 0], [10, 10], [5, 3], [0, 10]], dtype=float)
    faces = triangulate_polygon(polygon)
    a, b, c = (polygon[faces[:, i]] for i in range(3))
    areas = 0.5 * np.abs(
        (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    )
    x, y = polygon[:, 0], polygon[:, 1]
    shoelace = 0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    assert len(faces) == 3 and areas.sum() == pytest.approx(shoelace)
    # no triangle pokes out of the polygon: centroids inside
    centroids = (a + b + c) / 3
    assert Path(polygon).contains_points(centroids).all()


def test_plate_corners_are_mid_plane_vertices():
    corners = np.array([[0, 0, 1], [2, 0, 1], [2, 1, 1.5], [0, 1, 1.5]], dtype=float)
    mesh = plate(corners, 0.1, (1, 1, 1))
    distance = np.linalg.norm(mesh.positions[None] - corners[:, None], axis=2).min(axis=1)
    assert distance.max() < 1e-6
    normal = np.array([0.0, -0.5, 1.0]) / np.linalg.norm([0.0, -0.5, 1.0])  # the plane z = 1 + y/2
    assert np.ptp(mesh.positions @ normal) == pytest.approx(0.1, rel=1e-5)
