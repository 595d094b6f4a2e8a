"""Deck coverage of single cameras against independent references: the footprint of a camera
looking straight down, OpenCV's projectPoints, projected segment lengths, and the island."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from patriot.evaluation.coverage import island_occluders
from patriot.geometry.camera import Camera, look_at_rotation
from patriot.geometry.coverage import (
    camera_coverage,
    deck_grid,
    in_view,
    lens_field_radius,
    pixel_scale,
)

SQUARE = np.array([[0.0, -50.0], [100.0, -50.0], [100.0, 50.0], [0.0, 50.0]])  # a 100 m square deck
NO_OCCLUDERS = np.zeros((0, 3, 3))
LENGTH_M = 17.1


def everywhere(points: np.ndarray) -> np.ndarray:
    return np.ones(len(points), dtype=bool)


def nadir_camera(width: int = 400, height: int = 300, focal: float = 1000.0) -> Camera:
    """100 m above (50, 0), looking straight down; image x along +x, image y along -y."""
    K = np.array([[focal, 0.0, (width - 1) / 2], [0.0, focal, (height - 1) / 2], [0.0, 0.0, 1.0]])
    R = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    return Camera("down", width, height, K, np.zeros(5), R, -R @ np.array([50.0, 0.0, 100.0]))


def oblique_camera(dist: np.ndarray | None = None) -> Camera:
    position = np.array([-20.0, -40.0, 30.0])
    R = look_at_rotation(position, np.array([60.0, 10.0, 0.0]))
    K = np.array([[1100.0, 0.0, 639.5], [0.0, 1100.0, 359.5], [0.0, 0.0, 1.0]])
    return Camera("oblique", 1280, 720, K, np.zeros(5) if dist is None else dist, R, -R @ position)


def opencv_sees(camera: Camera, points_xy: np.ndarray) -> np.ndarray:
    """Reference: OpenCV's projection inside the image (SPEC 1 pixel edges at -0.5), in front."""
    points = np.column_stack([points_xy, np.zeros(len(points_xy))])
    pixels = cv2.projectPoints(points, camera.rvec, camera.t, camera.K, camera.dist)[0].reshape(-1, 2)
    depth = (points @ camera.R.T + camera.t)[:, 2]
    u, v = pixels[:, 0], pixels[:, 1]
    return (depth > 0) & (u >= -0.5) & (u <= camera.width - 0.5) & (v >= -0.5) & (v <= camera.height - 0.5)


def test_camera_looking_down_sees_exactly_its_footprint():
    grid = deck_grid(SQUARE, 1.0, everywhere)
    seen = camera_coverage(nadir_camera(), grid, NO_OCCLUDERS, LENGTH_M, SQUARE).sees
    # The image edges (pixel -0.5 and 399.5, 299.5) meet the deck 100 m below at 50 ± 20 m and
    # 0 ± 15 m: the 40 × 30 cells with centres in x 30.5 … 69.5, y -14.5 … 14.5.
    centres = grid.centres()
    expected = (np.abs(centres[..., 0] - 50) < 20) & (np.abs(centres[..., 1]) < 15)
    assert seen.sum() == 1200
    np.testing.assert_array_equal(seen, expected)
    np.testing.assert_array_equal(seen.ravel(), opencv_sees(nadir_camera(), centres.reshape(-1, 2)))


@pytest.mark.parametrize("dist", [None, np.array([-0.08, 0.02, 0.0005, -0.0004, 0.0])])
def test_oblique_camera_matches_opencv(dist):
    camera = oblique_camera(dist)
    grid = deck_grid(SQUARE, 0.5, everywhere)
    seen = camera_coverage(camera, grid, NO_OCCLUDERS, LENGTH_M, SQUARE).sees
    reference = opencv_sees(camera, grid.centres().reshape(-1, 2))
    assert 0.1 < reference.mean() < 0.9  # the image edges cross the deck
    np.testing.assert_array_equal(seen.ravel(), reference)


def test_distortion_folding_back_is_not_seen():
    # r_d = r (1 - 0.3 r² + 0.02 r⁴) rises to 0.73 at r = 1.14 (past the image corner's 0.67) and
    # falls back to 0 at r = 2.24: OpenCV puts points 2.2 off axis about 40 px from the image
    # centre, but they lie far outside the lens's field.
    camera = oblique_camera(np.array([-0.3, 0.02, 0.0, 0.0, 0.0]))
    angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    in_camera = np.column_stack([2.2 * np.cos(angles), 2.2 * np.sin(angles), np.ones_like(angles)]) * 10.0
    points = (in_camera - camera.t) @ camera.R  # camera frame → deck frame
    assert lens_field_radius(camera) < 1.2
    assert opencv_sees_3d(camera, points).all()
    assert not in_view(camera, points).any()
    assert in_view(camera, (np.array([[0.1, 0.1, 1.0]]) * 10.0 - camera.t) @ camera.R).all()


def opencv_sees_3d(camera: Camera, points: np.ndarray) -> np.ndarray:
    pixels = cv2.projectPoints(points, camera.rvec, camera.t, camera.K, camera.dist)[0].reshape(-1, 2)
    u, v = pixels[:, 0], pixels[:, 1]
    return (u >= -0.5) & (u <= camera.width - 0.5) & (v >= -0.5) & (v <= camera.height - 0.5)


def test_nadir_pixel_size_is_focal_times_length_over_height():
    grid = deck_grid(SQUARE, 1.0, everywhere)
    coverage = camera_coverage(nadir_camera(), grid, NO_OCCLUDERS, LENGTH_M, SQUARE)
    # a plane parallel to the image: every heading is 1000 px/m × 17.1 m / 100 m = 171 px
    # (central differences of a projective map over 1 cm: error ~1e-9 px)
    np.testing.assert_allclose(coverage.pixels_broadside[coverage.sees], 171.0, rtol=1e-9)
    np.testing.assert_allclose(coverage.pixels_end_on[coverage.sees], 171.0, rtol=1e-9)
    assert np.isnan(coverage.pixels_broadside[~coverage.sees]).all()


def test_oblique_pixel_sizes_match_projected_segments(rng):
    camera = oblique_camera()
    points = rng.uniform([40.0, -30.0], [100.0, 50.0], (60, 2))
    points = points[opencv_sees(camera, points)]
    broadside, end_on = pixel_scale(camera, points)
    headings = np.radians(np.arange(0.0, 180.0, 0.5))
    direction = np.column_stack([np.cos(headings), np.sin(headings), np.zeros_like(headings)])
    for point, wide, narrow in zip(points, broadside, end_on, strict=True):
        centre = np.array([*point, 0.0])
        ends = np.concatenate([centre + LENGTH_M / 2 * direction, centre - LENGTH_M / 2 * direction])
        pixels = cv2.projectPoints(ends, camera.rvec, camera.t, camera.K, camera.dist)[0].reshape(2, -1, 2)
        lengths = np.linalg.norm(pixels[0] - pixels[1], axis=1)
        # Linearised at the centre, the segment's image differs from the true one by the second
        # order of (half length / distance): (8.6 m / 60 m or more)² ≈ 2 % at most here.
        np.testing.assert_allclose(LENGTH_M * wide, lengths.max(), rtol=0.03)
        np.testing.assert_allclose(LENGTH_M * narrow, lengths.min(), rtol=0.03)


def test_a_deck_point_behind_the_island_is_hidden(deck):
    # A camera low on the deck aft of the island, looking forward along the island's length.
    position = np.array([150.0, -27.0, 10.0])
    R = look_at_rotation(position, np.array([240.0, -20.0, 0.0]))
    K = np.array([[800.0, 0.0, 959.5], [0.0, 800.0, 539.5], [0.0, 0.0, 1.0]])
    camera = Camera("aft", 1920, 1080, K, np.zeros(5), R, -R @ position)
    grid = deck_grid(deck.outline, 1.0, deck.stands_on)
    sees = camera_coverage(camera, grid, island_occluders(deck), LENGTH_M, deck.outline).sees
    sees_bare = camera_coverage(camera, grid, NO_OCCLUDERS, LENGTH_M, deck.outline).sees

    def cell(x: float, y: float) -> tuple[int, int]:
        return int((y - grid.y0) // grid.cell_m), int((x - grid.x0) // grid.cell_m)

    # (230.5, -26.5) is straight behind the island (x 178–206, y -31…-23, 25 m high): the line
    # from the camera passes x = 178 at 6.5 m up; (230.5, -10.5) is clear of it to port.
    behind, beside = cell(230.5, -26.5), cell(230.5, -10.5)
    assert opencv_sees(camera, np.array([[230.5, -26.5], [230.5, -10.5]])).all()
    assert sees_bare[behind] and not sees[behind]
    assert sees[beside]
    assert not (sees & ~sees_bare).any()  # the island only ever hides cells
