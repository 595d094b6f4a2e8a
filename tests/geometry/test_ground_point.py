"""A person's and a vehicle's deck position from a box, against OpenCV's projection and undistortion."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from patriot.geometry.camera import Camera, look_at_rotation
from patriot.geometry.ground_point import (
    BoxEnds,
    cuboid_corners,
    ends_inside_image,
    place_cuboid,
    place_upright,
    place_upright_points,
)

TRACTOR = (3.7, 1.9, 1.3)


def island_camera() -> Camera:
    """A distorted camera 30 m up on the island looking over the deck (no skew: OpenCV has none)."""
    position = np.array([190.0, -27.0, 30.0])
    R = look_at_rotation(position, np.array([240.0, 5.0, 0.0]))
    K = np.array([[1500.0, 0.0, 955.0], [0.0, 1490.0, 545.0], [0.0, 0.0, 1.0]])
    dist = np.array([-0.12, 0.05, 0.001, -0.0008, -0.01])
    return Camera("island", 1920, 1080, K, dist, R, -R @ position)


def opencv_pixels(camera: Camera, points: np.ndarray) -> np.ndarray:
    """(n, 2) pixels of (n, 3) deck points by ``cv2.projectPoints``."""
    pixels, _ = cv2.projectPoints(
        np.asarray(points, dtype=float), camera.rvec, camera.t, camera.K, camera.dist
    )
    return pixels.reshape(-1, 2)


def opencv_ray_on_deck(camera: Camera, pixel: np.ndarray) -> np.ndarray:
    """Where the ray of ``pixel`` meets z = 0, by ``cv2.undistortPoints`` (K and distortion
    inverted by OpenCV) and the plane intersection written out."""
    normalised = cv2.undistortPoints(
        np.asarray(pixel, dtype=float).reshape(1, 1, 2),
        camera.K,
        camera.dist,
        None,
        None,
        None,
        (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14),
    ).reshape(2)
    direction = camera.R.T @ np.array([normalised[0], normalised[1], 1.0])
    centre = -camera.R.T @ camera.t
    return (centre + direction * (-centre[2] / direction[2]))[:2]


def deck_spots(seed: int, n: int = 40) -> np.ndarray:
    """(n, 2) random deck spots in the camera's view, metres."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(215.0, 270.0, n), rng.uniform(-15.0, 25.0, n)])


def test_the_foot_ray_meets_the_deck_where_opencv_says():
    camera = island_camera()
    for spot in deck_spots(1):
        foot = opencv_pixels(camera, [[spot[0], spot[1], 0.0]])[0]
        placed = place_upright_points(camera, foot, None, footprint_radius_m=0.0)
        # both invert the same model (OpenCV iterates its undistortion to 1e-14): a millimetre
        # covers the iteration's residual at 50–80 m range
        np.testing.assert_allclose(placed.xy, opencv_ray_on_deck(camera, foot), atol=1e-3)
        np.testing.assert_allclose(placed.xy, spot, atol=1e-3)


def test_foot_and_head_rays_of_an_upright_body_meet_at_its_spot():
    camera = island_camera()
    heights = np.random.default_rng(3).uniform(1.6, 2.0, 40)
    for spot, height in zip(deck_spots(2), heights, strict=True):
        foot, head = opencv_pixels(camera, [[spot[0], spot[1], 0.0], [spot[0], spot[1], height]])
        placed = place_upright_points(camera, foot, head, height_m=height, footprint_radius_m=0.0)
        np.testing.assert_allclose(placed.xy, spot, atol=1e-3)  # exact rays: as for the foot alone
        # the head ray alone, with the right height, lands there too
        alone = place_upright_points(camera, None, head, height_m=height, footprint_radius_m=0.0)
        np.testing.assert_allclose(alone.xy, spot, atol=1e-3)


def test_the_foot_rays_spread_is_its_pixel_sigma_over_the_sine_of_its_elevation():
    camera = island_camera()
    spot = np.array([250.0, 5.0, 0.0])
    foot = opencv_pixels(camera, [spot])[0]
    placed = place_upright_points(camera, foot, None, footprint_radius_m=0.0, edge_sigma_px=2.0)
    to_spot = spot - camera.center
    distance = np.linalg.norm(to_spot)
    sine = -to_spot[2] / distance
    perpendicular = distance * 2.0 / math.sqrt(camera.K[0, 0] * camera.K[1, 1])
    eigen = np.sort(np.linalg.eigvalsh(placed.covariance))
    # along the ray's azimuth the perpendicular σ stretches by 1 / sin(elevation); across it stays
    assert math.sqrt(eigen[1]) == pytest.approx(perpendicular / sine, rel=1e-6)
    assert math.sqrt(eigen[0]) == pytest.approx(perpendicular, rel=1e-6)


def test_a_box_with_no_end_in_view_or_above_the_horizon_is_not_placed():
    camera = island_camera()
    assert (
        place_upright(camera, np.array([900.0, 400.0, 920.0, 440.0]), BoxEnds(top=False, bottom=False))
        is None
    )
    sky = np.array([900.0, -300.0, 920.0, -250.0])  # rows above the image: rays toward the sky
    assert place_upright(camera, sky, BoxEnds()) is None


def test_edges_on_the_image_border_are_not_seen():
    camera = island_camera()
    ends = ends_inside_image(np.array([-0.5, 100.0, 30.0, 1079.5]), camera)
    assert ends == BoxEnds(left=False, top=True, right=True, bottom=False)


@pytest.mark.parametrize("yaw_deg", [0.0, 35.0, 90.0, 150.0, -60.0])
def test_a_cuboids_box_gives_its_position(yaw_deg):
    camera = island_camera()
    x, y = 236.0, -8.0
    pixels = opencv_pixels(camera, cuboid_corners(x, y, math.radians(yaw_deg), TRACTOR))
    box = np.concatenate([pixels.min(axis=0), pixels.max(axis=0)])
    placed = place_cuboid(camera, box, TRACTOR)
    # four exact edges, three unknowns: the fit meets them; the heading's mirror solution about the
    # viewing ray moves the centre by centimetres under perspective, well inside 0.1 m
    assert math.hypot(placed.xy[0] - x, placed.xy[1] - y) < 0.1
    assert np.all(np.linalg.eigvalsh(placed.covariance) > 0)
