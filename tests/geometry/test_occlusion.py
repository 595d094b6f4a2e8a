"""Segments through triangles against a brute-force reference: points sampled along each segment
tested for lying inside a box, the box's surface being the triangles."""

from __future__ import annotations

import numpy as np
import pytest

from patriot.geometry.occlusion import segments_blocked, segments_hit_box
from patriot.synth.meshes.primitives import box

LO, HI = np.array([10.0, -4.0, 0.0]), np.array([18.0, 4.0, 25.0])
SAMPLES = 4001  # points along each segment for the reference


def box_triangles(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return box((lo + hi) / 2, hi - lo, (0.5, 0.5, 0.5)).positions.reshape(-1, 3, 3).astype(float)


def sampled_inside(origins: np.ndarray, ends: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(n,) bool: some sampled point of each segment lies inside the box [lo, hi]."""
    s = np.linspace(0.0, 1.0, SAMPLES)[None, :, None]
    points = origins[:, None] + s * (ends - origins)[:, None]
    return np.all((points > lo) & (points < hi), axis=2).any(axis=1)


def random_segments(rng, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Segments between random points around the box, both ends outside it."""
    low, high = np.array([-10.0, -25.0, 0.0]), np.array([40.0, 25.0, 40.0])
    origins, ends = rng.uniform(low, high, (n, 3)), rng.uniform(low, high, (n, 3))
    outside = lambda p: ~np.all((p >= LO - 0.5) & (p <= HI + 0.5), axis=1)  # noqa: E731
    keep = outside(origins) & outside(ends)
    return origins[keep], ends[keep]


def test_blocked_matches_sampled_reference(rng):
    origins, ends = random_segments(rng, 3000)
    blocked = segments_blocked(origins, ends, box_triangles(LO, HI))
    # A segment grazing the box can go either way between the exact test and the sampling (points
    # 0.02 m apart on segments up to ~80 m long); the reference decides only where the samples
    # agree for a box shrunk and one grown by 0.05 m, more than twice the sample spacing.
    deep = sampled_inside(origins, ends, LO + 0.05, HI - 0.05)
    near = sampled_inside(origins, ends, LO - 0.05, HI + 0.05)
    decided = deep == near
    assert decided.mean() > 0.95 and 0.1 < blocked.mean() < 0.9  # both outcomes well represented
    np.testing.assert_array_equal(blocked[decided], deep[decided])
    assert not (blocked & ~near).any() and not (deep & ~blocked).any()


def test_box_filter_agrees_with_exact_test(rng):
    origins, ends = random_segments(rng, 2000)
    hits = segments_hit_box(origins, ends, LO, HI)
    blocked = segments_blocked(origins, ends, box_triangles(LO, HI))
    assert not (blocked & ~hits).any()  # a filter: never drops a segment the triangles stop
    np.testing.assert_array_equal(hits, blocked)  # and for the box itself, exactly the same


def test_end_point_on_a_face_is_not_blocked():
    triangles = box_triangles(LO, HI)
    camera = np.array([0.0, 0.0, 30.0])
    on_wall = np.array([[LO[0], 0.0, 5.0]])  # on the box's near face: seen
    behind = np.array([[HI[0] + 1.0, 0.0, 0.0]])  # on the deck behind the box: hidden
    at_foot = np.array([[LO[0] - 0.01, 0.0, 0.0]])  # on the deck 1 cm in front of the wall
    assert not segments_blocked(camera, on_wall, triangles)[0]
    assert segments_blocked(camera, behind, triangles)[0]
    assert not segments_blocked(camera, at_foot, triangles)[0]


def test_a_segment_along_a_face_plane_or_with_no_triangles():
    triangles = box_triangles(LO, HI)
    along = segments_blocked(np.array([0.0, HI[1], 30.0]), np.array([[40.0, HI[1] + 1.0, 30.0]]), triangles)
    assert not along[0]  # above the box, never inside it
    assert segments_blocked(np.zeros(3), np.ones((4, 3)), np.zeros((0, 3, 3))).tolist() == [False] * 4
    with pytest.raises(ValueError, match=r"\(t, 3, 3\)"):
        segments_blocked(np.zeros(3), np.ones((1, 3)), np.zeros((2, 3)))
