"""Data the whole system shares: the deck and its zones, aircraft models and keypoints, the
support equipment's sizes, and the camera rig files (read as cameras by :mod:`patriot.geometry.rigs`).

Everything here is read from JSON files in this folder (one per deck, rig and aircraft type), so
heads, decoders, painters, solvers, the renderer and the board all read the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Literal, get_args

import cv2
import numpy as np

from patriot.errors import PatriotError
from patriot.io import read_json

ASSETS_DIR = Path(str(resources.files("patriot") / "assets"))
Wings = Literal["spread", "folded"]
"""An aircraft's wing states, each with its own keypoints and mesh."""
WINGS: tuple[Wings, ...] = get_args(Wings)


def wing_state(value: object) -> Wings | None:
    """The wing state ``value`` names (one of :data:`WINGS`), else None."""
    return next((state for state in WINGS if state == value), None)


#: How far outside a polygon a point may lie and still count as on it, metres. OpenCV measures in
#: float32, whose rounding of deck coordinates (|x| < 400 m) is under 3e-5 m: a point on an edge
#: stays inside, and 0.1 mm is far below anything a deck position means.
EDGE_TOLERANCE_M = 1e-4


def polygon_signed_distance(polygon: np.ndarray, points_xy: np.ndarray) -> np.ndarray:
    """(m,) signed distance from each of (m, 2) points to the edge of the closed (n, 2) polygon,
    in the points' unit: positive inside, negative outside (OpenCV's ``pointPolygonTest``, in
    float32; any simple polygon, convex or not)."""
    contour = np.asarray(polygon, dtype=np.float32).reshape(-1, 1, 2)
    points = np.asarray(points_xy, dtype=float).reshape(-1, 2).tolist()
    return np.array([cv2.pointPolygonTest(contour, (x, y), True) for x, y in points], dtype=float)


@dataclass(frozen=True)
class Zone:
    """A named deck zone: polygon (n, 2) in deck metres."""

    name: str
    polygon: np.ndarray

    def contains(self, points_xy: np.ndarray) -> np.ndarray:
        """(m, 2) deck points → (m,) bool, inside the polygon (its edge, to
        :data:`EDGE_TOLERANCE_M`, counts as inside)."""
        return polygon_signed_distance(self.polygon, points_xy) >= -EDGE_TOLERANCE_M


@dataclass(frozen=True)
class Deck:
    """The flight deck (SPEC 2) in the deck frame. Polygons are (n, 2) arrays, metres."""

    name: str
    outline: np.ndarray
    island_footprint: np.ndarray
    island_height: float
    zones: tuple[Zone, ...]
    raw: dict[str, Any]

    def zone(self, name: str) -> Zone:
        for zone in self.zones:
            if zone.name == name:
                return zone
        raise KeyError(name)

    def zones_at(self, x: float, y: float) -> list[str]:
        """Names of every zone containing the deck point (x, y)."""
        return [z.name for z in self.zones if z.contains(np.array([[x, y]]))[0]]

    def stands_on(self, points_xy: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
        """(m, 2) deck points → (m,) bool: inside the outline at least ``margin_m`` metres from its
        edge, and not on the island's footprint (where an aircraft's reference point can be)."""
        points = np.asarray(points_xy, dtype=float).reshape(-1, 2)
        from_edge = polygon_signed_distance(self.outline, points)
        inside = from_edge >= (margin_m if margin_m > 0.0 else -EDGE_TOLERANCE_M)
        return inside & ~Zone("island", self.island_footprint).contains(points)


@dataclass(frozen=True)
class AircraftModel:
    """An aircraft type's 17 named keypoints and their 3D model coordinates.

    points_spread / points_folded: (17, 3) metres in the model frame (origin at the reference point,
    +x to the nose, +y to the left wing, +z up). skeleton and flip_pairs are index pairs.
    """

    class_name: str
    keypoint_names: tuple[str, ...]
    points_spread: np.ndarray
    points_folded: np.ndarray
    skeleton: tuple[tuple[int, int], ...]
    flip_pairs: tuple[tuple[int, int], ...]
    sigmas: np.ndarray
    length: float
    span: float
    height: float
    raw: dict[str, Any]

    def points(self, wings: str = "spread") -> np.ndarray:
        """(17, 3) model keypoints for ``wings`` = "spread" or "folded"."""
        if wings == "spread":
            return self.points_spread
        if wings == "folded":
            return self.points_folded
        raise PatriotError(f"wings must be 'spread' or 'folded', got {wings!r}")


def load_deck(name: str = "nimitz") -> Deck:
    """Load a deck file from ``assets/deck/<name>.json``."""
    path = ASSETS_DIR / "deck" / f"{name}.json"
    if not path.exists():
        raise PatriotError(f"unknown deck {name!r} (no {path.name} in {path.parent})")
    return _load_deck_cached(str(path))


@lru_cache(maxsize=8)
def _load_deck_cached(path: str) -> Deck:
    data = read_json(path)
    zones = tuple(Zone(z["name"], np.asarray(z["polygon"], dtype=float)) for z in data["zones"])
    return Deck(
        name=data["name"],
        outline=np.asarray(data["outline"], dtype=float),
        island_footprint=np.asarray(data["island"]["footprint"], dtype=float),
        island_height=float(data["island"]["height"]),
        zones=zones,
        raw=data,
    )


def aircraft_classes() -> list[str]:
    """Class names of the aircraft types with a keypoint file in ``assets/aircraft``."""
    return list(_aircraft_files())


def own_kind(class_name: str) -> str:
    """Every class its own kind: the strict rule, the fusion's and association's default."""
    return class_name


def asset_kind(class_name: str) -> str:
    """What two estimates must share to be one asset: ``"aircraft"`` for every aircraft type
    (detectors confuse F/A-18s, E-2s and MH-60s, and two aircraft never stand within a few metres;
    the track's vote settles the type), else the class itself. The fusion's duplicate cut and
    cross-camera grouping and the tracker's association all use this rule."""
    return "aircraft" if class_name in _aircraft_files() else class_name


@lru_cache(maxsize=1)
def _aircraft_files() -> tuple[str, ...]:
    # read once: the solver asks per pose and time step, and a directory listing costs ~0.3 ms
    return tuple(sorted(p.stem for p in (ASSETS_DIR / "aircraft").glob("*.json")))


@lru_cache(maxsize=16)
def load_aircraft(class_name: str) -> AircraftModel:
    """Load an aircraft type's keypoint file ``assets/aircraft/<class_name>.json``."""
    path = ASSETS_DIR / "aircraft" / f"{class_name}.json"
    if not path.exists():
        raise PatriotError(f"unknown aircraft class {class_name!r} (known: {', '.join(aircraft_classes())})")
    data = read_json(path)
    names = tuple(data["keypoints"])
    index = {n: i for i, n in enumerate(names)}
    where = path.name
    try:
        spread = np.array([data["points_spread"][n] for n in names], dtype=float)
    except KeyError as exc:
        raise PatriotError(f"{where}: points_spread lacks keypoint {exc.args[0]!r}") from None
    folded = spread.copy()
    for n, p in data.get("points_folded", {}).items():
        if n not in index:
            raise PatriotError(f"{where}: points_folded names unknown keypoint {n!r}")
        folded[index[n]] = p
    pairs = lambda key: tuple((index[a], index[b]) for a, b in data[key])  # noqa: E731
    return AircraftModel(
        class_name=data["class"],
        keypoint_names=names,
        points_spread=spread,
        points_folded=folded,
        skeleton=pairs("skeleton"),
        flip_pairs=pairs("flip_pairs"),
        sigmas=np.asarray(data["sigmas"], dtype=float),
        length=float(data["length"]),
        span=float(data["span"]),
        height=float(data["height"]),
        raw=data,
    )


@dataclass(frozen=True)
class VehicleModel:
    """A support-equipment class (``assets/vehicles/<class>.json``): its length along its front,
    width and height in metres (the box its mesh fills), the default ``paint`` (a livery name) and
    whether the shipped detector was trained on it (``detector_trained``; the others come from
    labelled boxes only, e.g. the oracle pipeline's)."""

    class_name: str
    description: str
    length: float
    width: float
    height: float
    paint: str
    detector_trained: bool

    @property
    def size(self) -> tuple[float, float, float]:
        """(length, width, height), metres."""
        return (self.length, self.width, self.height)


def vehicle_classes() -> list[str]:
    """Class names of the support equipment with a file in ``assets/vehicles``, tractor first."""
    names = sorted(p.stem for p in (ASSETS_DIR / "vehicles").glob("*.json"))
    return sorted(names, key=lambda name: name != "tractor")


@lru_cache(maxsize=16)
def load_vehicle(class_name: str) -> VehicleModel:
    """Load a support-equipment file ``assets/vehicles/<class_name>.json``."""
    path = ASSETS_DIR / "vehicles" / f"{class_name}.json"
    if not path.exists():
        raise PatriotError(f"unknown vehicle class {class_name!r} (known: {', '.join(vehicle_classes())})")
    data = read_json(path)
    try:
        return VehicleModel(
            class_name=str(data["class"]),
            description=str(data["description"]),
            length=float(data["length"]),
            width=float(data["width"]),
            height=float(data["height"]),
            paint=str(data["paint"]),
            detector_trained=bool(data["detector_trained"]),
        )
    except KeyError as exc:
        raise PatriotError(f"{path.name}: lacks {exc.args[0]!r}") from None
