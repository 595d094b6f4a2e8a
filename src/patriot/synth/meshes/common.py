"""Parts the aircraft share: wheels, wing folding, painted side numbers."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from patriot.synth.meshes.primitives import PLAIN, Mesh, concat, cylinder, rotation_about_axis, triangles

DARK_METAL = (0.22, 0.21, 0.20)
GEAR = (0.80, 0.80, 0.78)
TYRE = (0.06, 0.06, 0.06)
NUMBER = (0.12, 0.12, 0.13)


def wheel(contact: Sequence[float], radius: float, width: float, color: Sequence[float] = TYRE) -> Mesh:
    """A wheel rolling along x whose lowest vertex is the deck contact point ``contact`` (3,)."""
    contact = np.asarray(contact, dtype=np.float64)
    hub = np.add(contact, (0.0, 0.0, radius))
    # three rings (outer faces and the mid-plane), the mid ring's bottom vertex is ``contact``
    return cylinder(
        hub - (0, width / 2, 0), np.add(hub, (0, width / 2, 0)), radius, color, PLAIN, segments=16, rings=3
    )


def fold_about_x(
    corners: np.ndarray, hinge: np.ndarray, tip_index: int, tip_target: np.ndarray
) -> np.ndarray:
    """Turn a wing panel's corners (k, 3) about the line along x through ``hinge`` (3,).

    The angle is the one that carries corner ``tip_index`` onto ``tip_target`` (its folded keypoint)
    as seen along x; that corner is then set to ``tip_target`` exactly, so the folded mesh and the
    folded keypoints agree to the last digit (the file's rounding moves it by under a millimetre).
    """
    corners = np.asarray(corners, dtype=np.float64)
    before = corners[tip_index, 1:] - hinge[1:]
    after = np.asarray(tip_target, dtype=np.float64)[1:] - hinge[1:]
    angle = np.arctan2(after[1], after[0]) - np.arctan2(before[1], before[0])
    return fold_about_axis(corners, hinge, (1.0, 0.0, 0.0), angle, tip_index, tip_target)


def fold_about_axis(
    corners: np.ndarray,
    hinge: Sequence[float],
    axis: Sequence[float],
    angle_rad: float,
    tip_index: int | None = None,
    tip_target: Sequence[float] | None = None,
) -> np.ndarray:
    """Rotate corners (k, 3) by ``angle_rad`` about ``axis`` through ``hinge``; optionally snap a tip."""
    rotation = rotation_about_axis(axis, angle_rad)
    hinge = np.asarray(hinge, dtype=np.float64)
    turned = (np.asarray(corners, dtype=np.float64) - hinge) @ rotation.T + hinge
    if tip_index is not None and tip_target is not None:
        turned[tip_index] = tip_target
    return turned


# Seven-segment digits: segments a-g as (x0, y0, x1, y1) in a 0.6 × 1 cell, y up.
_SEGMENTS = {
    "a": (0.05, 1.0, 0.55, 1.0),
    "b": (0.55, 1.0, 0.55, 0.5),
    "c": (0.55, 0.5, 0.55, 0.0),
    "d": (0.05, 0.0, 0.55, 0.0),
    "e": (0.05, 0.5, 0.05, 0.0),
    "f": (0.05, 1.0, 0.05, 0.5),
    "g": (0.05, 0.5, 0.55, 0.5),
}
_DIGITS = {
    "0": "abcdef",
    "1": "bc",
    "2": "abged",
    "3": "abgcd",
    "4": "fgbc",
    "5": "afgcd",
    "6": "afgedc",
    "7": "abc",
    "8": "abcdefg",
    "9": "abcfgd",
}


def painted_digits(
    text: str,
    center: Sequence[float],
    normal: Sequence[float],
    up: Sequence[float],
    height: float,
    color: Sequence[float] = NUMBER,
) -> Mesh:
    """Seven-segment ``text`` painted on a surface facing ``normal``, centred at ``center``.

    The digits read correctly for a viewer on the ``normal`` side; ``up`` is the text's up direction.
    """
    normal = np.asarray(normal, dtype=np.float64)
    normal /= np.linalg.norm(normal)
    up = np.asarray(up, dtype=np.float64) - normal * (np.asarray(up) @ normal)
    up /= np.linalg.norm(up)
    right = np.cross(-normal, up)
    stroke = 0.12
    advance = 0.85
    origin = (
        np.asarray(center, dtype=np.float64)
        - right * height * (advance * len(text) - 0.25) / 2
        - up * height / 2
    )
    quads = []
    for position, character in enumerate(text):
        for segment in _DIGITS.get(character, ""):
            x0, y0, x1, y1 = _SEGMENTS[segment]
            a = origin + height * ((position * advance + x0) * right + y0 * up)
            b = origin + height * ((position * advance + x1) * right + y1 * up)
            along = (b - a) / np.linalg.norm(b - a)
            across = np.cross(normal, along) * stroke * height / 2
            a, b = a - along * stroke * height / 2, b + along * stroke * height / 2
            quads.append([[a - across, b - across, b + across], [a - across, b + across, a + across]])
    if not quads:
        return triangles(np.zeros((0, 3, 3)), color)
    return triangles(np.array(quads).reshape(-1, 3, 3), color, PLAIN)


def digits_on_plate(
    text: str, corners: np.ndarray, thickness: float, height: float, color: Sequence[float] = NUMBER
) -> Mesh:
    """``text`` on both faces of a plate with mid-plane ``corners`` (k, 3), centred on its centroid."""
    corners = np.asarray(corners, dtype=np.float64)
    normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
    normal /= np.linalg.norm(normal)
    center = corners.mean(axis=0)
    faces = [
        painted_digits(
            text, center + sign * normal * (thickness / 2 + 0.01), sign * normal, (0, 0, 1), height, color
        )
        for sign in (1.0, -1.0)
    ]
    return concat(faces)
