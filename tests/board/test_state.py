"""Derived deck facts and staleness, checked against the deck file's own polygons."""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.path import Path

from patriot.board.state import STALE_AFTER_S, LiveAsset, class_info, derive_facts, footprint
from tests.board.conftest import pose, record


def live(asset_id, x, y, yaw=0.0, cls="fa18", wings=None):
    return LiveAsset(asset_id, cls, x, y, yaw, 1.0, "confirmed", False, 0.0, 0.0, wings)


def test_footprint_is_the_model_rectangle_at_the_pose(fa18):
    corners = footprint("fa18", 100.0, 5.0, 90.0, None)
    # nose toward port: the length lies along +y, the span along x
    assert np.ptp(corners[:, 1]) == pytest.approx(fa18.length)
    assert np.ptp(corners[:, 0]) == pytest.approx(fa18.span)
    assert corners.mean(axis=0) == pytest.approx([100.0, 5.0])
    folded = footprint("fa18", 0, 0, 0.0, "folded")
    assert np.ptp(folded[:, 1]) == pytest.approx(fa18.raw["span_folded"])


def test_a_wing_over_the_foul_line_fouls_the_deck(deck, fa18):
    """Reference point outside the landing area, but the wingtip reaches in: foul."""
    landing = Path(np.asarray(deck.raw["landing_area"]["polygon"]))
    # walk to starboard from inside the landing area until the reference point just leaves it
    x, y = 150.0, 10.0
    while landing.contains_point((x, y)):
        y -= 0.1
    y -= 1.0  # 1 m outside; half the span (6.15 m) still reaches back in
    assert not landing.contains_point((x, y))
    facts, zones_of = derive_facts([live("T1", x, y, yaw=0.0)], deck)
    assert facts["foul_deck"] is True and "landing area" not in zones_of.get("T1", [])
    far = y - fa18.span  # well clear
    facts, _ = derive_facts([live("T1", x, far, yaw=0.0)], deck)
    assert facts["foul_deck"] is False


def test_zone_occupancy_matches_the_deck_model(deck, rng):
    xs = rng.uniform(0, 333, 40)
    ys = rng.uniform(-32, 45, 40)
    assets = [live(f"A{i}", x, y) for i, (x, y) in enumerate(zip(xs, ys, strict=True))]
    facts, zones_of = derive_facts(assets, deck)
    for asset in assets:
        assert sorted(zones_of.get(asset.id, [])) == sorted(deck.zones_at(asset.x, asset.y))
    for name, ids in facts["zones"].items():
        assert ids == [a.id for a in assets if name in deck.zones_at(a.x, a.y)]


def test_class_sizes(fa18):
    assert (class_info("fa18").length, class_info("fa18").span) == (fa18.length, fa18.span)
    assert class_info("person").category == "person"
    assert class_info("fuel_truck").category == "equipment" and class_info("fuel_truck").length > 5
    assert class_info("something_new").category == "equipment"  # unknown classes still get drawn


def test_stale_after_not_being_seen(service):
    service.ingest_poses(record(0, 0.0, pose("T1", 100, 0), pose("T2", 150, 0)))
    steps = math.ceil(STALE_AFTER_S / 0.1) + 2
    for frame in range(1, steps + 1):
        t = frame * 0.1
        coasting = pose("T2", 150, 0, predicted=True, state="coasting")
        service.ingest_poses(record(frame, t, pose("T1", 100, 0), coasting))
        t2 = next(a for a in service.state()["assets"] if a["id"] == "T2")
        assert t2["last_seen_t"] == 0.0 and t2["predicted"] is True and t2["stale"] is True
    t1 = next(a for a in service.state()["assets"] if a["id"] == "T1")
    assert t1["stale"] is False
    # per-camera feeds: an asset nobody updates turns stale after STALE_AFTER_S of board time
    service.ingest_poses(record(100, 20.0, pose("C1", 60, 0), camera="pano_1"))
    service.ingest_poses(record(101, 20.0 + STALE_AFTER_S / 2, pose("C2", 70, 0), camera="pano_2"))
    assert {a["id"]: a["stale"] for a in service.state()["assets"]}["C1"] is False
    service.ingest_poses(record(102, 20.0 + 2 * STALE_AFTER_S, pose("C2", 70, 0), camera="pano_2"))
    assert {a["id"]: a["stale"] for a in service.state()["assets"]}["C1"] is True
