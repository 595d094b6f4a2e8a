"""The shipped data: deck, island rig, F/A-18 keypoint model."""

from __future__ import annotations

import numpy as np
from matplotlib.path import Path

from patriot.assets import aircraft_classes, load_aircraft
from patriot.geometry.camera import in_image, project_points


def test_deck_dimensions_and_zones(deck):
    outline = deck.outline
    assert outline[:, 0].max() - outline[:, 0].min() == 333
    assert 76 <= outline[:, 1].max() - outline[:, 1].min() <= 78
    names = {z.name for z in deck.zones}
    for required in ("bow", "waist", "fantail", "landing area", "street", "corral"):
        assert required in names
    assert {f"cat{i}" for i in range(1, 5)} <= names
    assert {f"elevator{i}" for i in range(1, 5)} <= names
    # the island is on the starboard side (y < 0)
    assert deck.island_footprint[:, 1].max() < 0
    # landing area angled about 9° to port
    assert abs(deck.raw["landing_area"]["angle_deg"] - 9.0) < 1e-9
    assert "landing area" in deck.zones_at(60.0, 4.0)


def test_island_rig_covers_the_deck(rig, deck):
    """Every deck point more than 12 m from the island is seen by at least one camera; most by two."""
    assert len(rig) == 7
    assert sum(c.name.startswith("pano") for c in rig) == 5
    centers = np.array([c.center for c in rig if c.name.startswith("pano")])
    np.testing.assert_allclose(centers, centers[0][None].repeat(5, 0), atol=1e-9)  # co-located
    xs, ys = np.meshgrid(np.arange(0, 334, 2.0), np.arange(-40, 50, 2.0))
    points = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)])
    island = deck.island_footprint
    near_island = (
        (points[:, 0] > island[:, 0].min() - 12)
        & (points[:, 0] < island[:, 0].max() + 12)
        & (points[:, 1] < island[:, 1].max() + 12)
    )
    points = points[Path(deck.outline).contains_points(points[:, :2]) & ~near_island]
    seen = np.zeros(len(points), dtype=int)
    for camera in rig:
        pixels, depth = project_points(camera, points)
        seen += in_image(camera, pixels, depth)
    assert (seen == 0).sum() == 0, points[seen == 0][:5]
    assert (seen >= 2).mean() > 0.7


def test_fa18_keypoints(fa18):
    assert "fa18" in aircraft_classes()
    assert len(fa18.keypoint_names) == 17 and fa18.points_spread.shape == (17, 3)
    spread = fa18.points_spread
    # the reference point is the centre of the wings-spread bounding box, on the deck
    assert np.isclose(spread[:, 0].max() - spread[:, 0].min(), 17.1)
    assert np.isclose(spread[:, 1].max() - spread[:, 1].min(), 12.3)
    assert np.isclose(spread[:, 0].max() + spread[:, 0].min(), 0.0)
    assert np.isclose(spread[:, 1].max() + spread[:, 1].min(), 0.0)
    assert spread[:, 2].min() == 0.0
    # the nose points along +x, left is +y
    assert fa18.keypoint_names[int(np.argmax(spread[:, 0]))] == "nose"
    left = fa18.keypoint_names.index("wingtip_left")
    assert spread[left, 1] > 0
    # flip pairs mirror each other in y
    for a, b in fa18.flip_pairs:
        np.testing.assert_allclose(spread[a] * [1, -1, 1], spread[b])
    folded = fa18.points("folded")
    assert np.abs(folded[:, 1]).max() < 6.15 and folded[left, 2] > spread[left, 2]
    assert load_aircraft("fa18") is fa18


def test_every_aircraft_type_is_one_kind_and_other_classes_their_own():
    from patriot.assets import aircraft_classes, asset_kind

    assert {asset_kind(name) for name in aircraft_classes()} == {"aircraft"}
    assert asset_kind("person") == "person" and asset_kind("tractor") == "tractor"


def test_stands_on_agrees_with_opencv_point_polygon_test(deck):
    """Inside the outline by the margin and off the island, against cv2.pointPolygonTest's signed
    distance to the outline and its inside test of the island footprint."""
    import cv2

    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(-10.0, 345.0, 4000), rng.uniform(-45.0, 55.0, 4000)])
    outline = deck.outline.astype(np.float32).reshape(-1, 1, 2)
    island = deck.island_footprint.astype(np.float32).reshape(-1, 1, 2)
    for margin in (0.0, 1.0, 3.0):
        expected = np.array(
            [
                cv2.pointPolygonTest(outline, (float(x), float(y)), True) >= margin
                and cv2.pointPolygonTest(island, (float(x), float(y)), False) < 0
                for x, y in points
            ]
        )
        found = deck.stands_on(points, margin)
        assert (found == expected).mean() > 0.999  # float32 contours: a point on a boundary may differ
        assert found.sum() > 1000
