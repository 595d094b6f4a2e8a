"""The outline fit's parts on images whose edges are known exactly."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from patriot.geometry.camera import Camera, project_points
from patriot.geometry.outline import (
    EdgeGradients,
    OutlineModel,
    OutlineView,
    ScalePrior,
    edge_gradients,
    fit_outline,
    mesh_edge_points,
    search_edges,
    silhouette_mask,
)


def _camera() -> Camera:
    """A camera 60 m from the deck point (0, 0), 30 m up, looking at it (640×480, f = 900 px)."""
    from patriot.geometry.camera import look_at_rotation

    position = np.array([-50.0, -30.0, 30.0])
    R = look_at_rotation(position, np.array([0.0, 0.0, 0.0]))
    K = np.array([[900.0, 0, 319.5], [0, 900.0, 239.5], [0, 0, 1]])
    return Camera("cam", 640, 480, K, np.zeros(5), R, -R @ position)


def _box_triangles(length: float, width: float, height: float) -> np.ndarray:
    """(12, 3, 3) triangles of a box centred on the model origin, standing on the deck."""
    x, y = length / 2, width / 2
    corners = np.array([[sx * x, sy * y, z] for z in (0.0, height) for sy in (-1, 1) for sx in (-1, 1)])
    faces = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    return np.array(
        [corners[[a, b, c]] for a, b, c, d in faces] + [corners[[a, c, d]] for a, b, c, d in faces]
    )


def test_edge_points_lie_on_edges_and_cover_the_corners():
    triangles = _box_triangles(4.0, 2.0, 1.0)
    points = mesh_edge_points(triangles, spacing_m=0.25)
    corners = np.unique(triangles.reshape(-1, 3), axis=0)
    for corner in corners:
        assert np.min(np.linalg.norm(points - corner, axis=1)) < 1e-6
    # each point lies on one of the triangles' edges (the faces' diagonals are edges too)
    a = triangles.reshape(-1, 3)
    b = triangles[:, [1, 2, 0]].reshape(-1, 3)
    along = np.clip(np.einsum("pek,ek->pe", points[:, None] - a, b - a) / np.sum((b - a) ** 2, axis=1), 0, 1)
    nearest = a + along[:, :, None] * (b - a)
    assert np.all(np.min(np.linalg.norm(points[:, None] - nearest, axis=2), axis=1) < 1e-3)
    # the 4 m edges are sampled at least every 0.25 m
    long_edge = points[np.isclose(points[:, 1], -1.0) & np.isclose(points[:, 2], 0.0)]
    assert np.max(np.diff(np.sort(long_edge[:, 0]))) <= 0.25 + 1e-9


def test_silhouette_mask_matches_the_projected_corners():
    camera = _camera()
    triangles = _box_triangles(4.0, 2.0, 1.0)
    mask = silhouette_mask(triangles, camera, (camera.height, camera.width))
    pixels, _ = project_points(camera, triangles.reshape(-1, 3))
    rvec, _ = cv2.Rodrigues(camera.R)
    reference, _ = cv2.projectPoints(triangles.reshape(-1, 3), rvec, camera.t, camera.K, camera.dist)
    np.testing.assert_allclose(pixels, reference.reshape(-1, 2), atol=1e-6)
    hull = cv2.convexHull(reference.reshape(-1, 2).astype(np.float32))
    expected = np.zeros_like(mask)
    cv2.fillConvexPoly(expected, np.round(hull * 16).astype(np.int32), 255, cv2.LINE_8, 4)
    assert np.mean(mask != expected) < 0.002  # the box's silhouette is its corners' convex hull


@pytest.mark.parametrize("edge_x", [100.0, 100.3, 100.5, 100.8])
def test_edge_search_finds_a_blurred_step_to_a_tenth_of_a_pixel(edge_x):
    x = np.arange(200, dtype=float)
    # an area-sampled step at edge_x (the pixel at column c covers [c - 0.5, c + 0.5])
    row = 40.0 + 120.0 * np.clip(x + 0.5 - edge_x, 0.0, 1.0)
    image = np.repeat(np.repeat(row[None, :], 50, axis=0)[:, :, None], 3, axis=2).astype(np.uint8)
    gradients = edge_gradients(image)
    starts = np.array([[edge_x - 2.2, 25.0], [edge_x + 1.7, 20.0]])
    normals = np.array([[1.0, 0.0], [-1.0, 0.0]])
    offsets, found = search_edges(gradients, starts, normals, search_px=4.0, min_edge=5.0)
    assert found.all()
    np.testing.assert_allclose(starts[:, 0] + offsets * normals[:, 0], edge_x, atol=0.1)


def test_edge_gradients_of_a_ramp_are_its_slope_in_grey_levels_per_pixel():
    """grey = 2 x + 3 y: a symmetric blur keeps a linear ramp, so away from the borders (the blur's
    and the Sobel's reach, 4 px) gx = 2 and gy = 3; float32 sums of values below 256 are exact to
    about 1e-4."""
    y, x = np.mgrid[0:40, 0:50]
    grey = (2 * x + 3 * y).astype(np.uint8)
    gradients = edge_gradients(np.repeat(grey[:, :, None], 3, axis=2))
    np.testing.assert_allclose(gradients.gx[4:-4, 4:-4], 2.0, atol=1e-4)
    np.testing.assert_allclose(gradients.gy[4:-4, 4:-4], 3.0, atol=1e-4)


def test_edge_gradients_scale_the_sobel_by_an_eighth_exactly():
    """The Sobel scaled inside the filter gives the very floats of the unscaled one divided by 8
    (a power of two): the outline fits do not move."""
    image = np.random.default_rng(3).integers(0, 256, (30, 41, 3), dtype=np.uint8)
    grey = cv2.GaussianBlur(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(np.float32), (0, 0), 0.8)
    gradients = edge_gradients(image)
    np.testing.assert_array_equal(gradients.gx, cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3) / 8.0)
    np.testing.assert_array_equal(gradients.gy, cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3) / 8.0)


def test_edge_search_reports_no_edge_on_a_flat_image():
    flat = EdgeGradients(np.zeros((50, 50), np.float32), np.zeros((50, 50), np.float32))
    _, found = search_edges(flat, np.array([[25.0, 25.0]]), np.array([[0.0, 1.0]]), 4.0, 5.0)
    assert not found.any()


def _render_box(camera: Camera, triangles_model: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """A grey deck with the box drawn light at ``pose``, 4× supersampled (anti-aliased edges)."""
    from patriot.geometry.pose import planar_pose_to_deck

    scale = 4
    big = Camera(
        camera.name,
        camera.width * scale,
        camera.height * scale,
        camera.K * [[scale], [scale], [1]],
        camera.dist,
        camera.R,
        camera.t,
    )
    big.K[0, 2] = (camera.K[0, 2] + 0.5) * scale - 0.5
    big.K[1, 2] = (camera.K[1, 2] + 0.5) * scale - 0.5
    deck = planar_pose_to_deck(triangles_model.reshape(-1, 3), *pose)
    mask = silhouette_mask(deck, big, (big.height, big.width)).astype(np.float32) / 255.0
    small = cv2.resize(mask, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
    grey = (60.0 + 130.0 * small).astype(np.uint8)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)


def test_fit_recovers_the_pose_of_a_drawn_box():
    camera = _camera()
    triangles = _box_triangles(12.0, 3.0, 2.0)
    model = OutlineModel(triangles, mesh_edge_points(triangles))
    truth = (1.0, -0.5, math.radians(30.0))
    image = _render_box(camera, triangles, truth)
    start = (truth[0] + 0.3, truth[1] - 0.2, truth[2] + math.radians(1.5))
    fit = fit_outline(model, start, [OutlineView(camera, edge_gradients(image))])
    assert fit is not None
    assert math.hypot(fit.x - truth[0], fit.y - truth[1]) < 0.05
    assert abs(math.degrees(fit.yaw - truth[2])) < 0.1
    assert fit.inlier_fraction > 0.8 and fit.rms_px < 0.5
    assert np.all(np.sqrt(np.diag(fit.covariance)) < [0.05, 0.05, math.radians(0.1)])


def test_blocked_pixels_are_not_matched():
    camera = _camera()
    triangles = _box_triangles(12.0, 3.0, 2.0)
    model = OutlineModel(triangles, mesh_edge_points(triangles))
    truth = (0.0, 0.0, 0.0)
    image = _render_box(camera, triangles, truth)
    everything = np.ones((camera.height, camera.width), bool)
    assert fit_outline(model, truth, [OutlineView(camera, edge_gradients(image), everything)]) is None


def test_the_scale_fit_recovers_the_scales_of_a_drawn_box_and_its_pose():
    """A box drawn 4 % long and 3 % narrow, fitted with the nominal box: its length comes back
    within 0.4 % and its span within 0.8 % (a third of a pixel over the 3 m side's ~40 px: the
    drawn box's rasterised edges read it up to 0.7 % wide, the matching box too, next test), and
    its pose as well as the matching box's fit does (test above)."""
    camera = _camera()
    triangles = _box_triangles(12.0, 3.0, 2.0)
    model = OutlineModel(triangles, mesh_edge_points(triangles))
    truth = (1.0, -0.5, math.radians(30.0))
    image = _render_box(camera, triangles * [1.04, 0.97, 1.0], truth)
    start = (truth[0] + 0.2, truth[1] - 0.1, truth[2] + math.radians(1.0))
    views = [OutlineView(camera, edge_gradients(image))]
    fit = fit_outline(model, start, views, scale_prior=ScalePrior(sigma=0.03, weight_px=1.5))
    assert fit is not None
    assert fit.length_scale == pytest.approx(1.04, abs=0.004)
    assert fit.span_scale == pytest.approx(0.97, abs=0.008)
    assert math.hypot(fit.x - truth[0], fit.y - truth[1]) < 0.05
    assert abs(math.degrees(fit.yaw - truth[2])) < 0.1
    assert fit.scale_covariance.shape == (2, 2) and np.all(np.isfinite(fit.scale_covariance))
    held = fit_outline(model, start, views)  # the scales held at 1: the ends sit off their edges
    assert held.rms_px > fit.rms_px


def test_the_scale_prior_holds_a_nominal_box_at_scale_1_and_a_tight_one_holds_any():
    """The matching box's scales stay within 0.8 % of 1 (the previous test's third of a pixel);
    a prior of σ 0.0001 keeps a 4 % long box's scales within 0.1 % of 1 (the prior row outweighs
    the points)."""
    camera = _camera()
    triangles = _box_triangles(12.0, 3.0, 2.0)
    model = OutlineModel(triangles, mesh_edge_points(triangles))
    truth = (1.0, -0.5, math.radians(30.0))
    start = (truth[0] + 0.2, truth[1] - 0.1, truth[2] + math.radians(1.0))
    nominal = [OutlineView(camera, edge_gradients(_render_box(camera, triangles, truth)))]
    fit = fit_outline(model, start, nominal, scale_prior=ScalePrior(sigma=0.03, weight_px=1.5))
    assert abs(fit.length_scale - 1.0) < 0.008 and abs(fit.span_scale - 1.0) < 0.008
    long_box = _render_box(camera, triangles * [1.04, 1.0, 1.0], truth)
    views = [OutlineView(camera, edge_gradients(long_box))]
    held = fit_outline(model, start, views, scale_prior=ScalePrior(sigma=1e-4, weight_px=1.5))
    assert abs(held.length_scale - 1.0) < 0.001 and abs(held.span_scale - 1.0) < 0.001


def test_a_scale_prior_of_zero_width_is_refused():
    with pytest.raises(ValueError, match="scale prior"):
        ScalePrior(sigma=0.0, weight_px=1.5)
