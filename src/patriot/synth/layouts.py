"""Random flight-deck layouts: parked rows, taxiing aircraft, crew and support equipment (tow
tractors, fuel trucks, spotting dollies), without collisions.

Footprints are oriented rectangles (length × span, or folded span) tested with the separating-axis
theorem; an aircraft's wheels (its gear keypoints) must stand on the deck, its tail may overhang the
edge as on a real carrier. Everything is drawn from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.path import Path as PolygonPath

from patriot.assets import Deck, load_aircraft, load_vehicle
from patriot.errors import PatriotError
from patriot.synth.scenario import AIRCRAFT_CLASSES, JERSEYS, Keyframe, ScenarioAsset

AIRCRAFT_WEIGHTS = {"fa18": 0.65, "e2": 0.2, "mh60": 0.15}
PAINT_WEIGHTS = {"navy-grey": 0.6, "light-grey": 0.15, "dark-grey": 0.15, "tan": 0.05, "blue": 0.05}
LAYOUTS = ("parked", "taxi", "crowded", "sparse")  # the random mix of `patriot synth`
# A deck given over to support equipment (a few aircraft, many vehicles): `patriot synth --layout
# equipment` makes training sets for the vehicle classes, which the random mix shows rarely.
EQUIPMENT_LAYOUT = "equipment"
ALL_LAYOUTS = (*LAYOUTS, EQUIPMENT_LAYOUT)
VEHICLE_CLASSES = ("tractor", "fuel_truck", "spotting_dolly")
# Share of parked aircraft with their wings spread (just recovered, waiting to launch, in
# maintenance). Parked rows alone were all folded, and they outnumber the taxiing aircraft, so the
# first `patriot synth` sets held 6 % spread F/A-18s: the HRNet trained on them put a spread
# aircraft's wingtips where folded ones would be, and the solver then took its folded model.
VEHICLE_PAINTS = {
    "tractor": ("yellow", "white", "yellow", "dark-grey"),
    "fuel_truck": ("white", "yellow", "white", "light-grey"),
    "spotting_dolly": ("yellow", "yellow", "white", "dark-grey"),
}
PARKED_SPREAD = 0.5  # → about a third of all aircraft spread (tests/synth/test_randomize.py)


@dataclass
class Placed:
    """An asset being placed: class, pose, footprint rectangle (4, 2) in deck metres."""

    class_name: str
    x: float
    y: float
    yaw_deg: float
    wings: str
    footprint: np.ndarray


def rectangle(x: float, y: float, yaw_deg: float, length: float, width: float) -> np.ndarray:
    """(4, 2) corners of a length × width rectangle centred at (x, y), long axis along yaw."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    half = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * [length / 2, width / 2]
    return half @ np.array([[c, s], [-s, c]]) + [x, y]


def polygons_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test for two convex polygons (k, 2)."""
    for polygon in (a, b):
        edges = np.roll(polygon, -1, axis=0) - polygon
        for normal in np.column_stack([-edges[:, 1], edges[:, 0]]):
            pa, pb = a @ normal, b @ normal
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def footprint_size(class_name: str, wings: str) -> tuple[float, float]:
    """(length, width) of an asset's footprint in metres (wings folded or spread for aircraft)."""
    if class_name in AIRCRAFT_CLASSES:
        model = load_aircraft(class_name)
        span = float(model.raw.get("span_folded", model.span)) if wings == "folded" else model.span
        return model.length, span
    if class_name in VEHICLE_CLASSES:
        size = load_vehicle(class_name).size
        return size[0] + 0.2, size[1] + 0.2
    return 0.7, 0.7


class DeckLayout:
    """Places assets on the deck one by one, rejecting overlaps, wheels off the deck, the island."""

    def __init__(self, deck: Deck, rng: np.random.Generator, clearance_m: float = 0.8) -> None:
        self.deck = deck
        self.rng = rng
        self.clearance = clearance_m
        self.outline = PolygonPath(deck.outline)
        self.placed: list[Placed] = []
        lo, hi = deck.island_footprint.min(axis=0) - 1.0, deck.island_footprint.max(axis=0) + 1.0
        self._obstacles = [np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])]

    def fits(self, class_name: str, x: float, y: float, yaw_deg: float, wings: str) -> Placed | None:
        """The placement if it is free and standing on the deck, else None."""
        length, width = footprint_size(class_name, wings)
        footprint = rectangle(x, y, yaw_deg, length + self.clearance, width + self.clearance)
        if class_name in AIRCRAFT_CLASSES:
            model = load_aircraft(class_name)
            c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
            wheels = [
                model.points(wings)[model.keypoint_names.index(n)][:2]
                for n in ("nose_gear", "main_gear_left", "main_gear_right")
            ]
            feet = np.array(wheels) @ np.array([[c, s], [-s, c]]) + [x, y]
            feet = np.vstack([feet, [[x, y]]])
        else:
            feet = footprint
        if not _inside_with_margin(self.outline, feet, 0.8):
            return None
        for other in [p.footprint for p in self.placed] + self._obstacles:
            if polygons_overlap(footprint, other):
                return None
        return Placed(class_name, x, y, yaw_deg, wings, footprint)

    def add(self, placed: Placed) -> Placed:
        self.placed.append(placed)
        return placed

    def try_random(
        self, class_name: str, wings: str, yaw_deg: float | None = None, attempts: int = 40
    ) -> Placed | None:
        """Anywhere on the deck (heading along the deck ± 40° unless given)."""
        lo, hi = self.deck.outline.min(axis=0), self.deck.outline.max(axis=0)
        for _ in range(attempts):
            x, y = self.rng.uniform(lo[0] + 5, hi[0] - 5), self.rng.uniform(lo[1] + 3, hi[1] - 3)
            yaw = (
                yaw_deg
                if yaw_deg is not None
                else float(self.rng.choice([0.0, 180.0]) + self.rng.normal(0, 25))
            )
            placed = self.fits(class_name, x, y, yaw, wings)
            if placed is not None:
                return self.add(placed)
        return None

    def _parked_wings(self) -> str:
        return "spread" if self.rng.random() < PARKED_SPREAD else "folded"

    def park_row(self, count: int) -> list[Placed]:
        """Up to ``count`` aircraft (folded but a ``PARKED_SPREAD`` share) nose-in along one stretch
        of the deck edge."""
        outline = self.deck.outline
        edge = int(self.rng.integers(len(outline)))
        a, b = outline[edge], outline[(edge + 1) % len(outline)]
        along = (b - a) / np.linalg.norm(b - a)
        inward = np.array([-along[1], along[0]])
        centre = outline.mean(axis=0)
        if (centre - a) @ inward < 0:
            inward = -inward
        angle = float(self.rng.choice([0.0, 30.0, -30.0, 45.0, -45.0]))
        heading = math.degrees(math.atan2(inward[1], inward[0])) + angle
        row = []
        s = float(self.rng.uniform(0, 10))
        length = float(np.linalg.norm(b - a))
        while s < length and len(row) < count:
            class_name = _choice(self.rng, AIRCRAFT_WEIGHTS)
            wings = self._parked_wings()
            size = footprint_size(class_name, wings)
            depth = size[0] / 2 - self.rng.uniform(0.5, 3.0)  # tails over the edge
            point = a + s * along + inward * depth
            placed = self.fits(
                class_name, float(point[0]), float(point[1]), heading + self.rng.normal(0, 2), wings
            )
            if placed is not None:
                row.append(self.add(placed))
                s += size[1] + self.rng.uniform(1.0, 3.0)
            else:
                s += 2.0
        return row

    def park_in_zone(self, zone_name: str, count: int) -> list[Placed]:
        """Up to ``count`` aircraft (folded but a ``PARKED_SPREAD`` share) packed in a named deck
        zone, all at one heading."""
        try:
            polygon = self.deck.zone(zone_name).polygon
        except KeyError:
            return []
        heading = float(self.rng.uniform(-180.0, 180.0))
        lo, hi = polygon.min(axis=0), polygon.max(axis=0)
        zone = PolygonPath(polygon)
        packed = []
        for _ in range(count * 12):
            if len(packed) >= count:
                break
            x, y = self.rng.uniform(lo, hi)
            if not zone.contains_point((x, y)):
                continue
            class_name = _choice(self.rng, AIRCRAFT_WEIGHTS)
            wings = self._parked_wings()
            placed = self.fits(class_name, float(x), float(y), heading + self.rng.normal(0, 3), wings)
            if placed is not None:
                packed.append(self.add(placed))
        return packed


def _inside_with_margin(outline: PolygonPath, points: np.ndarray, margin: float) -> bool:
    """All points inside the polygon and at least ``margin`` metres from its edges."""
    if not outline.contains_points(points).all():
        return False
    vertices = outline.vertices
    a, b = vertices, np.roll(vertices, -1, axis=0)
    for p in points:
        d = b - a
        t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.einsum("ij,ij->i", d, d), 0, 1)
        if np.min(np.linalg.norm(p - (a + t[:, None] * d), axis=1)) < margin:
            return False
    return True


def _choice(rng: np.random.Generator, weights: dict[str, float]) -> str:
    names = list(weights)
    p = np.array([weights[n] for n in names])
    return names[int(rng.choice(len(names), p=p / p.sum()))]


def layout_counts(layout: str, rng: np.random.Generator) -> dict[str, Any]:
    """How much of each kind a ``layout`` (one of ``ALL_LAYOUTS``) holds: aircraft rows (count and
    aircraft per row, drawn here), taxiing aircraft, and (min, max) people and vehicles of each
    class (drawn by :func:`random_assets`).

    The random mix (``LAYOUTS``) draws exactly what it always drew, in the same order (every
    layout's row and taxi counts, then the one asked for), and places no fuel trucks or spotting
    dollies: a recorded ``patriot synth`` command (the shipped weights' training data) still
    renders its scenes (tests/synth/test_recorded_datasets.py). The two newer vehicle classes come
    with the ``equipment`` layout only."""
    if layout == EQUIPMENT_LAYOUT:
        return dict(
            rows=int(rng.integers(0, 2)),
            per_row=5,
            taxi=int(rng.integers(0, 2)),
            people=(2, 8),
            tractors=(2, 5),
            fuel_truck=(2, 4),
            spotting_dolly=(3, 6),
        )
    if layout not in LAYOUTS:
        raise PatriotError(f"unknown deck layout {layout!r} (known: {', '.join(ALL_LAYOUTS)})")
    mix = {
        "parked": dict(
            rows=int(rng.integers(2, 4)),
            per_row=8,
            taxi=int(rng.integers(0, 2)),
            people=(4, 10),
            tractors=(1, 3),
        ),
        "taxi": dict(
            rows=int(rng.integers(0, 2)),
            per_row=5,
            taxi=int(rng.integers(1, 4)),
            people=(2, 8),
            tractors=(0, 2),
        ),
        "crowded": dict(
            rows=int(rng.integers(3, 6)),
            per_row=10,
            taxi=int(rng.integers(1, 3)),
            people=(10, 25),
            tractors=(2, 6),
        ),
        "sparse": dict(rows=0, per_row=0, taxi=int(rng.integers(0, 3)), people=(0, 4), tractors=(0, 2)),
    }
    return mix[layout]


def place_vehicle(
    place: DeckLayout, rng: np.random.Generator, class_name: str, parked: list[Placed]
) -> Placed | None:
    """A fuel truck or spotting dolly: a dolly half the time under a parked aircraft's tail (at its
    main gear, facing it, as one moves an aircraft by its wheels), else anywhere at any heading."""
    if class_name == "spotting_dolly" and parked and rng.random() < 0.5:
        target = parked[int(rng.integers(len(parked)))]
        length = footprint_size(target.class_name, target.wings)[0]
        c, s = math.cos(math.radians(target.yaw_deg)), math.sin(math.radians(target.yaw_deg))
        x, y = target.x - c * (length / 2 + 2.0), target.y - s * (length / 2 + 2.0)
        placed = place.fits(class_name, x, y, target.yaw_deg, "spread")
        if placed is not None:
            return place.add(placed)
    return place.try_random(class_name, "spread", float(rng.uniform(-180, 180)))


def random_assets(
    deck: Deck, rng: np.random.Generator, layout: str, duration_s: float
) -> list[ScenarioAsset]:
    """The assets of one random scene (``layout`` in ALL_LAYOUTS), keyframed over ``duration_s``."""
    place = DeckLayout(deck, rng)
    parked: list[Placed] = []
    movers: list[Placed] = []
    counts = layout_counts(layout, rng)
    for _ in range(counts["rows"]):
        parked += place.park_row(int(rng.integers(2, counts["per_row"] + 1)))
    if layout in ("parked", "crowded"):
        zones = ["street", "six-pack", "corral", "fantail", "bow", "waist"]
        for zone in rng.choice(zones, size=int(rng.integers(1, 4)), replace=False):
            parked += place.park_in_zone(str(zone), int(rng.integers(2, 7)))
    for _ in range(counts["taxi"]):
        class_name = _choice(rng, AIRCRAFT_WEIGHTS)
        wings = "spread" if rng.random() < 0.5 else "folded"
        placed = place.try_random(class_name, wings)
        if placed is not None:
            movers.append(placed)
    crew: list[Placed] = []
    for _ in range(int(rng.integers(*counts["tractors"], endpoint=True))):
        if parked and rng.random() < 0.5:  # hitched to a parked aircraft's nose
            target = parked[int(rng.integers(len(parked)))]
            length = footprint_size(target.class_name, target.wings)[0]
            c, s = math.cos(math.radians(target.yaw_deg)), math.sin(math.radians(target.yaw_deg))
            x, y = target.x + c * (length / 2 + 3.0), target.y + s * (length / 2 + 3.0)
            placed = place.fits("tractor", x, y, target.yaw_deg + 180.0, "spread")
            placed = place.add(placed) if placed is not None else None
        else:
            placed = place.try_random("tractor", "spread", float(rng.uniform(-180, 180)))
        if placed is not None:
            crew.append(placed)
    for class_name in ("fuel_truck", "spotting_dolly"):
        if class_name not in counts:  # the random mix: none (layout_counts)
            continue
        for _ in range(int(rng.integers(*counts[class_name], endpoint=True))):
            placed = place_vehicle(place, rng, class_name, parked)
            if placed is not None:
                crew.append(placed)
    for _ in range(int(rng.integers(*counts["people"], endpoint=True))):
        placed = place.try_random("person", "spread", float(rng.uniform(-180, 180)))
        if placed is not None:
            crew.append(placed)
    assets = []
    for i, item in enumerate(parked + movers + crew):
        moving = item in movers or (item.class_name == "person" and rng.random() < 0.4)
        assets.append(_asset(f"{item.class_name.upper()}{i:02d}", item, moving, duration_s, rng))
    return assets


def _asset(
    asset_id: str, item: Placed, moving: bool, duration_s: float, rng: np.random.Generator
) -> ScenarioAsset:
    start = Keyframe(0.0, item.x, item.y, item.yaw_deg)
    frames = [start]
    if moving and duration_s > 0:
        speed = rng.uniform(1.0, 1.6) if item.class_name == "person" else rng.uniform(1.5, 5.0)
        turn = rng.normal(0.0, 8.0)  # deg/s
        yaw_end = item.yaw_deg + turn * duration_s
        mean_yaw = math.radians((item.yaw_deg + yaw_end) / 2)
        distance = speed * duration_s
        frames.append(
            Keyframe(
                duration_s,
                item.x + distance * math.cos(mean_yaw),
                item.y + distance * math.sin(mean_yaw),
                yaw_end,
            )
        )
    aircraft = item.class_name in AIRCRAFT_CLASSES
    paint = None
    if aircraft:
        paint = _choice(rng, PAINT_WEIGHTS)
    elif item.class_name == "person":
        paint = str(rng.choice(sorted(JERSEYS)))
    elif item.class_name in VEHICLE_CLASSES:
        paint = str(rng.choice(VEHICLE_PAINTS[item.class_name]))
    side_number = str(int(rng.integers(100, 1000))) if aircraft and rng.random() < 0.7 else None
    return ScenarioAsset(
        asset_id, item.class_name, tuple(frames), item.wings if aircraft else "spread", side_number, paint
    )
