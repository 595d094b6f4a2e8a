"""The shipped rig's coverage of the deck: the blind area abeam the island, the summary's sums."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from patriot.evaluation.coverage import camera_warnings, format_summary, rig_coverage, summarise
from patriot.geometry.camera import Camera


@pytest.fixture(scope="module")
def shipped(rig, deck):
    coverage = rig_coverage(rig, deck, cell_m=1.0)
    return coverage, summarise(coverage, deck)


def cell_of(coverage, x: float, y: float) -> tuple[int, int]:
    grid = coverage.grid
    return int((y - grid.y0) // grid.cell_m), int((x - grid.x0) // grid.cell_m)


def opencv_in_image(camera: Camera, point: np.ndarray) -> bool:
    pixel = cv2.projectPoints(point[None], camera.rvec, camera.t, camera.K, camera.dist)[0].reshape(2)
    depth = (camera.R @ point + camera.t)[2]
    u, v = pixel
    return bool(depth > 0 and -0.5 <= u <= camera.width - 0.5 and -0.5 <= v <= camera.height - 0.5)


def crosses_island_face(camera: Camera, point: np.ndarray, face_x: float, deck) -> bool:
    """Whether the line from the camera to ``point`` meets the island's face at x = face_x inside
    the face (the footprint's y range, 0 … island height): worked out on that plane alone."""
    centre = camera.center
    s = (face_x - centre[0]) / (point[0] - centre[0])
    if not 0 < s < 1:
        return False
    y, z = (centre + s * (point - centre))[1:]
    y_min, y_max = deck.island_footprint[:, 1].min(), deck.island_footprint[:, 1].max()
    return bool(y_min < y < y_max and 0 < z < deck.island_height)


def test_centreline_abeam_the_island_is_blind(shipped, rig, deck):
    coverage, summary = shipped
    cameras = {c.name: c for c in rig}
    x_min, x_max = deck.island_footprint[:, 0].min(), deck.island_footprint[:, 0].max()
    # The centreline abeam the island, 23 m to port of it: below the panoramic cameras' lower
    # image edge (17° + 14° down: the deck from 52 m out). It is in both fixed cameras' images,
    # but they hang 1 m off the island's end faces, 3 m below its top, and the island is in the way.
    for x in (188.5, 192.5, 196.5):
        point = np.array([x, 0.5, 0.0])
        assert not any(opencv_in_image(c, point) for c in rig if c.name.startswith("pano"))
        assert opencv_in_image(cameras["fixed_fwd"], point) and opencv_in_image(cameras["fixed_aft"], point)
        assert crosses_island_face(cameras["fixed_fwd"], point, x_max, deck)
        assert crosses_island_face(cameras["fixed_aft"], point, x_min, deck)
        assert coverage.count[cell_of(coverage, x, 0.5)] == 0
    blind = [area for area in summary.weak_areas if area.cameras == 0]
    largest = max(blind, key=lambda area: area.area_m2)
    x0, x1, y0, y1 = largest.box
    assert x0 <= 192 <= x1 and y0 <= 0 <= y1
    assert x_min - 1 <= x0 and x1 <= x_max + 1  # within the island's fore-and-aft extent
    assert largest.area_m2 > 500
    assert largest.seen_by == ()


def test_an_area_seen_from_the_panorama_counts_its_cameras(shipped, rig):
    coverage, _ = shipped
    point = np.array([120.5, 20.5, 0.0])  # the waist, 80 m aft of the island: open to several views
    expected = sum(opencv_in_image(camera, point) for camera in rig)  # nothing hides it
    assert expected >= 2
    assert coverage.count[cell_of(coverage, 120.5, 20.5)] == expected


def test_summary_adds_up(shipped):
    coverage, summary = shipped
    grid = coverage.grid
    assert summary.deck_area_m2 == pytest.approx(grid.on_deck.sum() * grid.cell_area_m2)
    assert sum(summary.area_m2.values()) == pytest.approx(summary.deck_area_m2)
    assert sum(summary.share.values()) == pytest.approx(1.0)
    for camera, entry in zip(coverage.cameras, summary.cameras, strict=True):
        assert entry.deck_area_m2 == camera.sees.sum() * grid.cell_area_m2
        assert 0.0 <= entry.image_deck_share + entry.image_island_share <= 1.0
    listed = {k: sum(a.area_m2 for a in summary.weak_areas if a.cameras == int(k)) for k in ("0", "1")}
    for key in ("0", "1"):
        assert listed[key] + summary.unlisted_weak_area_m2[key] == pytest.approx(summary.area_m2[key])
    for area in summary.weak_areas:
        assert len(area.seen_by) == area.cameras
    text = format_summary(summary, title="the island rig")
    assert len(text.splitlines()) <= 40 and "no camera" in text


def test_best_camera_shows_the_aircraft_largest(shipped):
    coverage, _ = shipped
    stack = np.stack([c.pixels_broadside for c in coverage.cameras])
    seen = coverage.count > 0
    np.testing.assert_array_equal(coverage.best("pixels_broadside")[seen], np.nanmax(stack[:, seen], axis=0))
    assert np.isnan(coverage.best("pixels_broadside")[~seen]).all()
    end_on = coverage.best("pixels_end_on")[seen]
    assert np.all(end_on <= coverage.best("pixels_broadside")[seen])


def test_four_of_five_panoramic_cameras_show_mostly_sea_and_sky(shipped):
    _, summary = shipped
    pano = [c for c in summary.cameras if c.name.startswith("pano")]
    assert sum(c.image_deck_share < 0.4 for c in pano) == 4


def test_warns_of_cameras_that_cannot_see_the_deck(rig, deck):
    inside = rig[5]
    inside = Camera(
        "inside",
        inside.width,
        inside.height,
        inside.K,
        inside.dist,
        inside.R,
        -inside.R @ [192.0, -27.0, 10.0],
    )
    below = Camera(
        "below", inside.width, inside.height, inside.K, inside.dist, inside.R, -inside.R @ [100.0, 0.0, -2.0]
    )
    warnings = camera_warnings([*rig, inside, below], deck)
    assert len(warnings) == 2
    assert "'inside'" in warnings[0] and "inside the island" in warnings[0]
    assert "'below'" in warnings[1] and "below the deck" in warnings[1]
    coverage = rig_coverage([inside], deck, cell_m=2.0)
    assert coverage.count.sum() == 0
