"""The ship: flight deck with painted markings, hull, island superstructure, and the sea around it.

Everything is read from the deck file (assets/deck/nimitz.json): the outline, the island footprint
and height, the landing area, catapults, elevators and the centre lines. Markings are thin quads
1.5 cm above the deck, cut to the deck outline.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.path import Path as PolygonPath

from patriot.assets import Deck
from patriot.synth.meshes.primitives import DECK, GLASS, PLAIN, SEA, Mesh, box, concat, prism, triangles

NON_SKID = (0.20, 0.205, 0.215)
HULL = (0.43, 0.45, 0.48)
ISLAND = (0.55, 0.57, 0.60)
WHITE = (0.85, 0.85, 0.82)
YELLOW = (0.85, 0.68, 0.08)
RED = (0.70, 0.10, 0.08)
BLACK = (0.05, 0.05, 0.05)
STEEL = (0.11, 0.11, 0.12)
WATER = (0.04, 0.10, 0.16)

MARK_HEIGHT = 0.015  # m above the deck
WATERLINE = -18.0  # m: the flight deck's height above the sea


def deck_mesh(deck: Deck) -> Mesh:
    """The flight deck surface (z = 0), its edge and the hull down to the waterline."""
    hull = prism(deck.outline, WATERLINE, 0.0, HULL, PLAIN, caps=False)
    surface = triangles(_polygon_triangles(deck.outline, 0.0), NON_SKID, DECK)
    return concat([hull, surface])


def markings_mesh(deck: Deck) -> Mesh:
    """Painted lines: landing area edges and foul line, centre lines, catapult tracks, elevators."""
    raw = deck.raw
    outline = PolygonPath(deck.outline)
    parts: list[Mesh] = []
    landing = np.asarray(raw["landing_area"]["polygon"], dtype=float)
    # starboard edge of the landing area: the foul line, red and white; port edge white
    parts.append(_line(landing[0], landing[1], 0.35, [RED, WHITE], dash=3.0, gap=0.0, outline=outline))
    parts.append(_line(landing[3], landing[2], 0.30, [WHITE], dash=6.0, gap=3.0, outline=outline))
    parts.append(_line(landing[0], landing[3], 0.30, [WHITE], dash=6.0, gap=0.0, outline=outline))
    axis = np.asarray(raw["markings"]["landing_centerline"], dtype=float)
    parts.append(_line(axis[0], axis[1], 0.25, [WHITE], dash=5.0, gap=5.0, outline=outline))
    centre = np.asarray(raw["markings"]["centerline"], dtype=float)
    parts.append(_line(centre[0], centre[1], 0.20, [YELLOW], dash=4.0, gap=4.0, outline=outline))
    for cat in raw["catapults"]:
        start, end = np.asarray(cat["start"], float), np.asarray(cat["end"], float)
        direction = (end - start) / np.linalg.norm(end - start)
        normal = np.array([-direction[1], direction[0]])
        parts.append(_line(start, end, 0.35, [STEEL], dash=1e9, gap=0.0, outline=outline))
        for offset in (-2.2, 2.2):
            parts.append(
                _line(start + offset * normal, end + offset * normal, 0.15, [WHITE], 3.0, 2.0, outline)
            )
        # jet blast deflector panel (lowered) behind the catapult start
        jbd = [start - 9 * direction - 3 * normal, start - 5 * direction - 3 * normal]
        parts.append(_line(jbd[0] + 3 * normal, jbd[1] + 3 * normal, 6.0, [STEEL], 1e9, 0.0, outline))
    for elevator in raw["elevators"]:
        polygon = np.asarray(elevator["polygon"], dtype=float)
        centroid = polygon.mean(axis=0)
        polygon = polygon + 0.3 * np.sign(centroid - polygon)  # paint just inside the edge
        for i in range(len(polygon)):
            a, b = polygon[i], polygon[(i + 1) % len(polygon)]
            parts.append(_line(a, b, 0.30, [YELLOW, BLACK], dash=0.6, gap=0.0, outline=outline))
    return concat([p for p in parts if p.n_triangles])


def island_mesh(deck: Deck) -> Mesh:
    """The island: a solid prism on the footprint, window band, a mast below the camera platform."""
    footprint = deck.island_footprint
    height = deck.island_height
    parts = [prism(footprint, 0.0, height, ISLAND, PLAIN)]
    lo, hi = footprint.min(axis=0), footprint.max(axis=0)
    centre = (lo + hi) / 2
    size = hi - lo
    for z0, z1 in ((height - 5.0, height - 3.6), (height - 10.0, height - 9.0)):
        parts.append(
            box((*centre, (z0 + z1) / 2), (size[0] + 0.1, size[1] + 0.1, z1 - z0), (0.08, 0.09, 0.10), GLASS)
        )
    parts.append(box((*centre, height - 1.0), (size[0] * 0.5, size[1] + 0.12, 0.5), (0.45, 0.47, 0.5), PLAIN))
    # hangar-door-like darker panel low on the inboard face, and the mast stub under the cameras
    parts.append(box((centre[0], hi[1] + 0.02, 3.0), (size[0] * 0.4, 0.05, 5.0), (0.40, 0.42, 0.45), PLAIN))
    mast_top = height + 4.5
    parts.append(box((*centre, (height + mast_top) / 2), (1.2, 1.2, mast_top - height), ISLAND, PLAIN))
    return concat(parts)


def sea_mesh(extent: float = 6000.0) -> Mesh:
    """A square of water at the waterline, ``extent`` metres across, centred on the ship."""
    x0, x1, y0, y1 = 166 - extent / 2, 166 + extent / 2, -extent / 2, extent / 2
    quad = np.array(
        [
            [[x0, y0, WATERLINE], [x1, y0, WATERLINE], [x1, y1, WATERLINE]],
            [[x0, y0, WATERLINE], [x1, y1, WATERLINE], [x0, y1, WATERLINE]],
        ]
    )
    return triangles(quad, WATER, SEA)


def _polygon_triangles(polygon: np.ndarray, z: float) -> np.ndarray:
    from patriot.synth.meshes.primitives import triangulate_polygon

    faces = triangulate_polygon(polygon)
    points = np.column_stack([polygon, np.full(len(polygon), z)])
    return points[faces]


def _line(
    a: np.ndarray,
    b: np.ndarray,
    width: float,
    colors: Sequence[Sequence[float]],
    dash: float,
    gap: float,
    outline: PolygonPath,
) -> Mesh:
    """A painted line from a to b (deck xy): dashes of ``dash`` m, ``gap`` m apart, colours cycling.

    Dashes whose four corners are not all on the deck are dropped.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    length = float(np.linalg.norm(b - a))
    direction = (b - a) / length
    across = np.array([-direction[1], direction[0]]) * width / 2
    step = min(dash, length) + gap
    starts = np.arange(0.0, length, step)
    tris, cols = [], []
    for i, s0 in enumerate(starts):
        s1 = min(s0 + dash, length)
        p0, p1 = a + s0 * direction, a + s1 * direction
        corners = np.array([p0 - across, p1 - across, p1 + across, p0 + across])
        if not outline.contains_points(corners).all():
            continue
        c3 = np.column_stack([corners, np.full(4, MARK_HEIGHT)])
        tris.extend([[c3[0], c3[1], c3[2]], [c3[0], c3[2], c3[3]]])
        cols.extend([colors[i % len(colors)]] * 2)
    if not tris:
        return triangles(np.zeros((0, 3, 3)), WHITE)
    mesh = triangles(np.array(tris), WHITE, DECK)
    mesh.colors = np.repeat(np.asarray(cols, dtype=np.float32), 3, axis=0)
    return mesh
