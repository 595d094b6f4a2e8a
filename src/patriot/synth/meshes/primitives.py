"""Triangle-soup meshes and the few primitives the procedural models are built from.

A :class:`Mesh` is a list of triangles, three vertices each (no index buffer: every triangle
carries its own normals, so flat shading is free and meshes concatenate by stacking). Positions are
metres in the model frame of whatever is being built; winding is not relied on (the shader lights
both sides), so primitives do not have to agree on it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

# Material codes, read by the fragment shader (shaders/scene.frag).
PLAIN = 0.0  # vertex colour as is
PAINT = 1.0  # vertex colour × the instance's paint colour (livery, jersey, tractor body)
DECK = 2.0  # non-skid: vertex colour with a grain, wet sheen
SEA = 3.0  # water: sky reflection, sun glint
GLASS = 4.0  # canopies and windows: dark with a strong highlight


@dataclass
class Mesh:
    """Triangles: positions and normals (3n, 3) float32, colors (3n, 3) in [0, 1], material (3n,)."""

    positions: np.ndarray
    normals: np.ndarray
    colors: np.ndarray
    material: np.ndarray

    @property
    def n_triangles(self) -> int:
        return len(self.positions) // 3

    def transformed(self, rotation: np.ndarray, translation: Sequence[float] = (0.0, 0.0, 0.0)) -> Mesh:
        """The mesh moved by p → rotation·p + translation ((3, 3) and (3,))."""
        rotation = np.asarray(rotation, dtype=np.float64)
        positions = self.positions @ rotation.T + np.asarray(translation, dtype=np.float64)
        return Mesh(
            positions.astype(np.float32),
            (self.normals @ rotation.T).astype(np.float32),
            self.colors,
            self.material,
        )

    def interleaved(self) -> np.ndarray:
        """(3n, 10) float32 rows: position, normal, colour, material — the vertex buffer layout."""
        return np.concatenate(
            [self.positions, self.normals, self.colors, self.material[:, None]], axis=1
        ).astype(np.float32)


def concat(meshes: Sequence[Mesh]) -> Mesh:
    """One mesh holding all the triangles of ``meshes``."""
    return Mesh(
        np.concatenate([m.positions for m in meshes]).astype(np.float32),
        np.concatenate([m.normals for m in meshes]).astype(np.float32),
        np.concatenate([m.colors for m in meshes]).astype(np.float32),
        np.concatenate([m.material for m in meshes]).astype(np.float32),
    )


def triangles(
    corners: np.ndarray,
    color: Sequence[float],
    material: float = PLAIN,
    normals: np.ndarray | None = None,
) -> Mesh:
    """A mesh from (t, 3, 3) triangle corners; flat normals unless (t, 3, 3) ``normals`` are given."""
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 3, 3)
    if normals is None:
        face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        length = np.linalg.norm(face, axis=1, keepdims=True)
        face = np.divide(face, length, out=np.zeros_like(face), where=length > 0)
        normals = np.repeat(face[:, None, :], 3, axis=1)
    n = len(corners) * 3
    return Mesh(
        corners.reshape(n, 3).astype(np.float32),
        np.asarray(normals, dtype=np.float32).reshape(n, 3),
        np.tile(np.asarray(color, dtype=np.float32), (n, 1)),
        np.full(n, material, dtype=np.float32),
    )


def triangulate_polygon(polygon: np.ndarray) -> np.ndarray:
    """Ear-clipping triangulation of a simple polygon (k, 2) → (k - 2, 3) vertex indices.

    (No triangulation ships with OpenCV, SciPy or NumPy; Delaunay does not respect concave
    boundaries. The polygons here have a few dozen vertices at most, so O(k³) is nothing.)
    """
    points = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    x, y = points[:, 0], points[:, 1]
    signed_area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    order = list(range(len(points))) if signed_area > 0 else list(range(len(points)))[::-1]
    result: list[tuple[int, int, int]] = []

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    guard = 0
    while len(order) > 3 and guard < 10_000:
        guard += 1
        for i in range(len(order)):
            ia, ib, ic = order[i - 1], order[i], order[(i + 1) % len(order)]
            a, b, c = points[ia], points[ib], points[ic]
            if cross(a, b, c) <= 1e-12:
                continue  # reflex or degenerate corner: not an ear
            inside = False
            for j in order:
                if j in (ia, ib, ic):
                    continue
                p = points[j]
                if cross(a, b, p) >= -1e-12 and cross(b, c, p) >= -1e-12 and cross(c, a, p) >= -1e-12:
                    inside = True
                    break
            if not inside:
                result.append((ia, ib, ic))
                order.pop(i)
                break
        else:
            raise ValueError("polygon is not simple (no ear found)")
    result.append((order[0], order[1], order[2]))
    return np.asarray(result, dtype=np.int64)


def _plane_basis(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit normal (Newell's method) and two in-plane axes of a planar 3D polygon (k, 3)."""
    nxt = np.roll(corners, -1, axis=0)
    normal = np.array(
        [
            np.sum((corners[:, 1] - nxt[:, 1]) * (corners[:, 2] + nxt[:, 2])),
            np.sum((corners[:, 2] - nxt[:, 2]) * (corners[:, 0] + nxt[:, 0])),
            np.sum((corners[:, 0] - nxt[:, 0]) * (corners[:, 1] + nxt[:, 1])),
        ]
    )
    normal /= np.linalg.norm(normal)
    u = corners[1] - corners[0]
    u -= normal * (u @ normal)
    u /= np.linalg.norm(u)
    return normal, u, np.cross(normal, u)


def plate(
    corners: Sequence[Sequence[float]], thickness: float, color: Sequence[float], material: float = PAINT
) -> Mesh:
    """A thin plate (wing, fin, strake) on the planar polygon ``corners`` (k, 3), ``thickness`` m.

    The polygon is the plate's mid-plane; its corners are vertices of the side walls, so a keypoint
    placed on a corner (a wingtip, a fin tip) is a vertex of the mesh.
    """
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 3)
    normal, u, v = _plane_basis(corners)
    flat = np.column_stack([(corners - corners[0]) @ u, (corners - corners[0]) @ v])
    faces = triangulate_polygon(flat)
    half = normal * thickness / 2
    top, bottom = corners + half, corners - half
    tris = [top[faces], bottom[faces]]
    k = len(corners)
    for i in range(k):
        j = (i + 1) % k
        tris.append(np.array([[top[i], top[j], corners[j]], [top[i], corners[j], corners[i]]]))
        tris.append(np.array([[corners[i], corners[j], bottom[j]], [corners[i], bottom[j], bottom[i]]]))
    return triangles(np.concatenate(tris), color, material)


def prism(
    polygon: np.ndarray,
    z0: float,
    z1: float,
    color: Sequence[float],
    material: float = PLAIN,
    caps: bool = True,
) -> Mesh:
    """A vertical prism: the (k, 2) polygon extruded from height z0 to z1 (walls, and caps)."""
    polygon = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    low = np.column_stack([polygon, np.full(len(polygon), z0)])
    high = np.column_stack([polygon, np.full(len(polygon), z1)])
    tris = []
    if caps:
        faces = triangulate_polygon(polygon)
        tris += [low[faces], high[faces]]
    nxt = np.roll(np.arange(len(polygon)), -1)
    tris.append(np.stack([low, low[nxt], high[nxt]], axis=1))
    tris.append(np.stack([low, high[nxt], high], axis=1))
    return triangles(np.concatenate(tris), color, material)


def box(
    center: Sequence[float], size: Sequence[float], color: Sequence[float], material: float = PLAIN
) -> Mesh:
    """An axis-aligned box of ``size`` (3,) metres centred at ``center`` (3,)."""
    cx, cy, cz = center
    sx, sy, sz = (s / 2 for s in size)
    polygon = np.array([[cx - sx, cy - sy], [cx + sx, cy - sy], [cx + sx, cy + sy], [cx - sx, cy + sy]])
    return prism(polygon, cz - sz, cz + sz, color, material)


def ring(
    center: Sequence[float], axis_u: np.ndarray, axis_v: np.ndarray, radii: tuple[float, float], n: int
) -> np.ndarray:
    """(n, 3) points of an ellipse center + ru·cos(a)·axis_u + rv·sin(a)·axis_v, a from 90° (top)."""
    angles = np.pi / 2 + 2 * np.pi * np.arange(n) / n
    return (
        np.asarray(center, dtype=np.float64)[None]
        + radii[0] * np.cos(angles)[:, None] * np.asarray(axis_u)[None]
        + radii[1] * np.sin(angles)[:, None] * np.asarray(axis_v)[None]
    )


def loft(
    rings: Sequence[np.ndarray],
    color: Sequence[float],
    material: float = PAINT,
    start_apex: Sequence[float] | None = None,
    end_apex: Sequence[float] | None = None,
    cap_start: bool = False,
    cap_end: bool = False,
    smooth: bool = True,
) -> Mesh:
    """A closed tube through ``rings`` (each (n, 3), same n), with optional apexes or flat caps.

    An apex closes the tube to a point (a nose); a flat cap closes it with a fan about the ring's
    centroid, which becomes a vertex (a nozzle's centre). With ``smooth`` the tube's normals are
    averaged over the faces around each vertex (a smoothly lit fuselage); caps stay flat.
    """
    grid = np.stack([np.asarray(r, dtype=np.float64) for r in rings])  # (m, n, 3)
    m, n, _ = grid.shape
    quads_a, quads_b = [], []
    for i in range(m - 1):
        for j in range(n):
            k = (j + 1) % n
            quads_a.append((i, j, i + 1, j, i + 1, k))
            quads_b.append((i, j, i + 1, k, i, k))
    index = np.array(quads_a + quads_b).reshape(-1, 3, 2)
    corners = grid[index[..., 0], index[..., 1]]
    normals = None
    if smooth:
        face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        accumulated = np.zeros((m, n, 3))
        for c in range(3):
            np.add.at(accumulated, (index[:, c, 0], index[:, c, 1]), face)
        length = np.linalg.norm(accumulated, axis=2, keepdims=True)
        accumulated = np.divide(accumulated, length, out=np.zeros_like(accumulated), where=length > 0)
        normals = accumulated[index[..., 0], index[..., 1]]
    parts = [triangles(corners, color, material, normals)]
    for apex, cap, r in ((start_apex, cap_start, grid[0]), (end_apex, cap_end, grid[-1])):
        tip = None if apex is None else np.asarray(apex, dtype=np.float64)
        if tip is None and cap:
            tip = r.mean(axis=0)
        if tip is not None:
            fan = np.stack([np.repeat(tip[None], n, 0), r, np.roll(r, -1, axis=0)], axis=1)
            parts.append(triangles(fan, color, material))
    return concat(parts)


def cylinder(
    p0: Sequence[float],
    p1: Sequence[float],
    radius: float,
    color: Sequence[float],
    material: float = PLAIN,
    segments: int = 12,
    rings: int = 2,
    radius_end: float | None = None,
    up: Sequence[float] = (0.0, 0.0, 1.0),
) -> Mesh:
    """A capped cylinder (or cone frustum) from p0 to p1; ``rings`` ≥ 2 rings along its length.

    The first vertex of every ring lies toward ``up`` and, with ``segments`` divisible by 4, one lies
    exactly opposite (a wheel's contact point with the deck, when ``up`` is +z).
    """
    p0, p1 = np.asarray(p0, dtype=np.float64), np.asarray(p1, dtype=np.float64)
    axis = (p1 - p0) / np.linalg.norm(p1 - p0)
    v = np.asarray(up, dtype=np.float64) - axis * (np.asarray(up) @ axis)
    if np.linalg.norm(v) < 1e-9:
        v = np.cross(axis, [1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.cross(axis, [0.0, 1.0, 0.0])
    v /= np.linalg.norm(v)
    u = np.cross(v, axis)
    r1 = radius if radius_end is None else radius_end
    stations = np.linspace(0.0, 1.0, rings)
    tube = [ring(p0 + s * (p1 - p0), u, v, (radius + s * (r1 - radius),) * 2, segments) for s in stations]
    return loft(tube, color, material, cap_start=True, cap_end=True, smooth=True)


def rotation_about_axis(axis: Sequence[float], angle_rad: float) -> np.ndarray:
    """(3, 3) rotation by ``angle_rad`` counter-clockwise about the unit ``axis`` (Rodrigues)."""
    import cv2

    axis = np.asarray(axis, dtype=np.float64)
    return cv2.Rodrigues(axis / np.linalg.norm(axis) * angle_rad)[0]


def rotation_z(angle_rad: float) -> np.ndarray:
    """(3, 3) rotation about +z (yaw)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
