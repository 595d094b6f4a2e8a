"""A person box's height against a person's at its foot ray's range, against OpenCV's projection."""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from patriot.errors import PatriotError
from patriot.geometry.camera import Camera, look_at_rotation
from patriot.geometry.ground_point import (
    PERSON_FOOTPRINT_RADIUS_M,
    PERSON_HEIGHT_M,
    BoxEnds,
)
from patriot.geometry.person_height import (
    PERSON_BODY_RADIUS_M,
    RING_POINTS,
    PersonHeightGate,
    expected_person_height_px,
)
from patriot.pipelines.ground_assets import GroundAssetPlacer, GroundBox, GroundConfig
from tests.geometry.test_ground_point import island_camera


def aft_camera() -> Camera:
    """A 960×540 camera 22 m up looking down the deck to the stern, 100–160 m off: crew 6–15 px tall."""
    position = np.array([177.0, -27.0, 22.0])
    R = look_at_rotation(position, np.array([40.0, 0.0, 0.0]))
    K = np.array([[760.0, 0.0, 479.5], [0.0, 760.0, 269.5], [0.0, 0.0, 1.0]])
    return Camera("aft", 960, 540, K, np.zeros(5), R, -R @ position)


def opencv_pixels(camera: Camera, points: np.ndarray) -> np.ndarray:
    """(n, 2) pixels of (n, 3) deck points by ``cv2.projectPoints``."""
    pixels, _ = cv2.projectPoints(
        np.asarray(points, dtype=float), camera.rvec, camera.t, camera.K, camera.dist
    )
    return pixels.reshape(-1, 2)


def towards(camera: Camera, spot: np.ndarray) -> np.ndarray:
    """The unit horizontal direction from the camera to a deck spot (2,)."""
    away = np.asarray(spot, float) - camera.center[:2]
    return away / np.linalg.norm(away)


def body_points(spot: np.ndarray, radius: float, count: int, height_m: float = PERSON_HEIGHT_M) -> np.ndarray:
    """(2·count, 3) points on the foot and head circles of an upright cylinder on ``spot``."""
    angles = np.linspace(0.0, 2.0 * math.pi, count, endpoint=False)
    ring = radius * np.column_stack([np.cos(angles), np.sin(angles)]) + spot
    return np.concatenate(
        [np.column_stack([ring, np.zeros(count)]), np.column_stack([ring, np.full(count, height_m)])]
    )


def body_box(
    camera: Camera,
    spot: np.ndarray,
    height_m: float = PERSON_HEIGHT_M,
    radius: float = PERSON_FOOTPRINT_RADIUS_M,
) -> np.ndarray:
    """The image box of an upright cylinder (``radius``, ``height_m`` tall) standing on ``spot``:
    the bounding box of 64 points on its foot and head circles, by OpenCV."""
    pixels = opencv_pixels(camera, body_points(spot, radius, 32, height_m))
    return np.concatenate([pixels.min(axis=0), pixels.max(axis=0)])


def blob_at_foot(box: np.ndarray, height_px: float = 3.0) -> np.ndarray:
    """A ``height_px`` tall, 2 px wide box with the same foot point as ``box``."""
    u = (box[0] + box[2]) / 2.0
    return np.array([u - 1.0, box[3] - height_px, u + 1.0, box[3]])


ISLAND_SPOTS = np.column_stack([np.linspace(220.0, 270.0, 11), np.linspace(-11.0, 25.0, 11)])
AFT_SPOTS = np.column_stack([np.linspace(20.0, 75.0, 12), np.linspace(-12.0, 12.0, 12)])


@pytest.mark.parametrize("radius", [PERSON_FOOTPRINT_RADIUS_M, PERSON_BODY_RADIUS_M])
@pytest.mark.parametrize("make_camera, spots", [(island_camera, ISLAND_SPOTS), (aft_camera, AFT_SPOTS)])
def test_the_expected_height_is_opencvs_projection_of_the_body(make_camera, spots, radius):
    camera = make_camera()
    for spot in spots:
        near = np.append(spot - radius * towards(camera, spot), 0.0)
        foot = opencv_pixels(camera, near[None])[0]
        expected = expected_person_height_px(camera, foot[None], footprint_radius_m=radius)[0]
        # the same 16-point foot and head circles, projected by cv2.projectPoints; the foot ray is
        # inverted by OpenCV-model undistortion iterated to 1e-14: a thousandth of a pixel covers
        # the residual at 50–160 m range
        rows = opencv_pixels(camera, body_points(spot, radius, RING_POINTS))[:, 1]
        assert expected == pytest.approx(rows.max() - rows.min(), abs=1e-3)


def test_a_body_side_on_to_a_steep_camera_is_taller_than_facing_it_and_passes():
    position = np.array([194.0, -24.0, 30.0])
    R = look_at_rotation(position, np.array([198.0, -20.0, 0.0]))  # about 80° down
    K = np.array([[1500.0, 0.0, 959.5], [0.0, 1500.0, 539.5], [0.0, 0.0, 1.0]])
    camera, gate = Camera("steep", 1920, 1080, K, np.zeros(5), R, -R @ position), PersonHeightGate()
    facing_only = replace(gate, body_radius_m=gate.footprint_radius_m)
    for spot in (np.array([198.0, -20.0]), np.array([196.0, -23.0]), np.array([200.0, -18.0])):
        facing = body_box(camera, spot)
        side_on = body_box(camera, spot, radius=PERSON_BODY_RADIUS_M)
        assert np.all(side_on[:2] > 0) and side_on[2] < camera.width and side_on[3] < camera.height
        assert side_on[3] - side_on[1] > 1.3 * (facing[3] - facing[1])  # the depth shows from above
        assert not facing_only.plausible(camera, side_on)  # a facing-only model would drop him
        assert gate.plausible(camera, facing) and gate.plausible(camera, side_on)
        assert not gate.plausible(camera, blob_at_foot(side_on))


@pytest.mark.parametrize("make_camera, spots", [(island_camera, ISLAND_SPOTS), (aft_camera, AFT_SPOTS)])
def test_a_true_persons_box_passes_and_a_3px_blob_on_the_same_foot_fails(make_camera, spots):
    camera, gate = make_camera(), PersonHeightGate()
    for spot in spots:
        for radius in (PERSON_FOOTPRINT_RADIUS_M, PERSON_BODY_RADIUS_M):  # facing the camera, side-on
            box = body_box(camera, spot, radius=radius)
            assert camera.width > box[2] and camera.height > box[3]  # whole in the image: judged
            assert box[3] - box[1] > 8.0  # a person this tall is more than the blob's 3 px apart
            assert gate.plausible(camera, box)
            assert not gate.plausible(camera, blob_at_foot(box))


def test_a_far_person_is_small_but_consistent_and_a_big_box_there_fails():
    camera, gate = aft_camera(), PersonHeightGate()
    spot = np.array([20.0, 0.0])  # 157 m off
    box = body_box(camera, spot)
    assert box[3] - box[1] < 12.0
    assert gate.plausible(camera, box)
    # a box three times a person's height with the same foot (an aircraft part taken for a person)
    tall = box.copy()
    tall[1] = box[3] - 3.0 * (box[3] - box[1])
    assert not gate.plausible(camera, tall)


def test_a_box_within_the_crews_height_spread_passes():
    camera, gate = island_camera(), PersonHeightGate()
    for height in (1.6, 2.0):  # about ±3 σ of the crew's body heights
        for spot in ISLAND_SPOTS:
            assert gate.plausible(camera, body_box(camera, spot, height))


def test_a_box_whose_foot_or_head_is_hidden_is_not_judged_by_its_height():
    camera, gate = island_camera(), PersonHeightGate()
    blob = blob_at_foot(body_box(camera, ISLAND_SPOTS[3]))
    assert gate.plausible(camera, blob, BoxEnds(bottom=False))
    assert gate.plausible(camera, blob, BoxEnds(top=False))
    assert not gate.plausible(camera, blob, BoxEnds())


def test_a_box_above_the_horizon_is_not_a_person_on_deck():
    camera, gate = aft_camera(), PersonHeightGate()
    # the camera looks 9° down with a 19.5° half field of view: rows above ~148 see the sky
    in_the_sky = np.array([400.0, 80.0, 403.0, 100.0])
    assert math.isnan(gate.expected(camera, in_the_sky)[0])
    assert not gate.plausible(camera, in_the_sky, BoxEnds())


def test_the_placer_with_the_gate_drops_the_blob_and_keeps_the_person():
    camera = island_camera()
    person = body_box(camera, ISLAND_SPOTS[5])
    blob = blob_at_foot(body_box(camera, ISLAND_SPOTS[9]))
    boxes = [GroundBox("island", "person", person, 0.8), GroundBox("island", "person", blob, 0.8)]
    cameras = {"island": camera}
    gated = GroundAssetPlacer(GroundConfig(person_height=PersonHeightGate())).camera_poses(boxes, cameras)
    ungated = GroundAssetPlacer(GroundConfig(person_height=None)).camera_poses(boxes, cameras)
    assert len(ungated) == 2
    assert [tuple(p.box) for p in gated] == [tuple(round(float(v), 2) for v in person)]
    np.testing.assert_allclose([gated[0].x, gated[0].y], ISLAND_SPOTS[5], atol=0.3)


@pytest.mark.parametrize(
    "settings",
    [
        {"box_sigma_px": -1.0},
        {"tolerance_sigma": 0.0},
        {"height_m": 0.0},
        {"box_sigma_fraction": math.nan},
        {"body_radius_m": 0.05},
    ],
)
def test_bad_gate_settings_are_one_line_errors(settings):
    with pytest.raises(PatriotError, match="person height gate"):
        PersonHeightGate(**settings)
