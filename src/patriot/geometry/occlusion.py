"""Line of sight through solid geometry: does a segment pass through any of a set of triangles?

The occluders are triangle soups in the deck frame (metres), e.g. the island superstructure as the
renderer draws it (``patriot.synth.meshes.ship.island_mesh``). A segment from a camera centre to a
deck point is blocked when it crosses any triangle strictly between its two ends; touching the end
point itself (a deck point at the foot of a wall) does not block it.

>>> import numpy as np
>>> wall = np.array([[[5.0, -1, 0], [5.0, 1, 0], [5.0, 0, 3]]])  # a triangle in the plane x = 5
>>> segments_blocked(np.array([0.0, 0, 1]), np.array([[10.0, 0, 1], [10.0, 5, 1]]), wall).tolist()
[True, False]
"""

from __future__ import annotations

import numpy as np

# Triangles nearly parallel to a segment (|det| below this, in m³ for metre-scale inputs) are
# skipped: such a segment grazes the triangle's plane and any hit would be numerical noise.
PARALLEL_EPS = 1e-12
# A hit within this fraction of the segment from either end is not a block: the end points
# themselves lie on surfaces (the camera on its mount, the deck point on the deck).
END_FRACTION = 1e-6
CHUNK = 4096  # segments tested at once: memory is CHUNK × triangles × 3 floats per temporary


def _check_triangles(triangles: np.ndarray) -> np.ndarray:
    triangles = np.asarray(triangles, dtype=float)
    if triangles.ndim != 3 or triangles.shape[1:] != (3, 3):
        raise ValueError(f"triangles must have shape (t, 3, 3), got {triangles.shape}")
    return triangles


def segments_hit_box(origins: np.ndarray, ends: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(n,) bool: segments ``origins`` (n, 3) or (3,) → ``ends`` (n, 3) meet the axis-aligned box
    [lo, hi] ((3,) each, metres). The slab test: a cheap filter before the triangle test."""
    ends = np.asarray(ends, dtype=float).reshape(-1, 3)
    origins = np.broadcast_to(np.asarray(origins, dtype=float), ends.shape)
    direction = ends - origins
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (lo - origins) / direction
        t1 = (hi - origins) / direction
    # a coordinate the segment does not change: inside the slab for all t, or never
    flat = direction == 0
    inside = (origins >= lo) & (origins <= hi)
    near = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(t0, t1))
    far = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(t0, t1))
    enter = np.maximum(near.max(axis=1), 0.0)
    leave = np.minimum(far.min(axis=1), 1.0)
    return enter <= leave


def segments_blocked(origins: np.ndarray, ends: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(n,) bool: the segment from ``origins`` (n, 3) or one origin (3,) to ``ends`` (n, 3) crosses
    one of ``triangles`` (t, 3, 3) strictly between its ends (Möller–Trumbore, vectorised).

    Segments that miss the triangles' bounding box are not tested further.
    """
    triangles = _check_triangles(triangles)
    ends = np.asarray(ends, dtype=float).reshape(-1, 3)
    origins = np.broadcast_to(np.asarray(origins, dtype=float), ends.shape)
    blocked = np.zeros(len(ends), dtype=bool)
    if not len(triangles) or not len(ends):
        return blocked
    corners = triangles.reshape(-1, 3)
    candidates = np.flatnonzero(segments_hit_box(origins, ends, corners.min(axis=0), corners.max(axis=0)))
    v0 = triangles[:, 0]
    edge1, edge2 = triangles[:, 1] - v0, triangles[:, 2] - v0  # (t, 3)
    for start in range(0, len(candidates), CHUNK):
        index = candidates[start : start + CHUNK]
        blocked[index] = _crosses(origins[index], ends[index] - origins[index], v0, edge1, edge2)
    return blocked


def _crosses(
    origins: np.ndarray, direction: np.ndarray, v0: np.ndarray, edge1: np.ndarray, edge2: np.ndarray
) -> np.ndarray:
    """(m,) bool for m segments (origin (m, 3) + s·direction, s in (0, 1)) against t triangles."""
    p = np.cross(direction[:, None, :], edge2[None])  # (m, t, 3)
    det = np.einsum("td,mtd->mt", edge1, p)
    usable = np.abs(det) > PARALLEL_EPS
    inverse = np.divide(1.0, det, out=np.zeros_like(det), where=usable)
    offset = origins[:, None, :] - v0[None]  # (m, t, 3)
    u = np.einsum("mtd,mtd->mt", offset, p) * inverse
    q = np.cross(offset, edge1[None])
    v = np.einsum("md,mtd->mt", direction, q) * inverse
    s = np.einsum("td,mtd->mt", edge2, q) * inverse  # where along the segment, 0 … 1
    hit = usable & (u >= 0) & (v >= 0) & (u + v <= 1) & (s > END_FRACTION) & (s < 1 - END_FRACTION)
    return hit.any(axis=1)
