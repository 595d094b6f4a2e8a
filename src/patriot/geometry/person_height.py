"""Is a box as tall as a person standing where its foot ray meets the deck?

A person box's foot point (bottom centre) gives, through the camera, the deck point where the body
stands (:func:`patriot.geometry.camera.pixels_to_deck`); an upright body of ``height_m`` standing
there has a known height in that camera's image (:func:`expected_person_height_px`: an upright
cylinder whose near edge stands on the foot ray's deck point, its foot and head circles projected
with the camera model, :func:`patriot.geometry.camera.project_points`, OpenCV's
``projectPoints``). A crew
member far off is small but as small as his range says; a deck light, a glint or a marking that
the detector takes for a person is a few pixels tall wherever its foot ray lands, far shorter
than a person there, unless it lies so far off that a person there is as small: the deck-edge
lights at the stern, 160 m from the aft island camera, are 6 px tall in its 960×540 image and so
would a person standing there be; no height tells those apart.

:class:`PersonHeightGate` compares the two: a box is plausible when its pixel height lies within
``tolerance_sigma`` σ of the expected height, σ the spread the box would have for a true person.
The expected height is a range: the box spans the body's depth along the line of sight as well as
its height, and that depth runs from the boots' (facing the camera) to the arms' span (side-on);
where a camera looks steeply down on a person the two differ by much, elsewhere by little. Below
the range or above it, the distance to it counts in σ of its end:

    σ² = box_sigma_px² + (box_sigma_fraction · h)² + (height_sigma_m / height_m · h)²

with h the expected height in pixels. The first two terms are the people detector's box-height
error about the model, fitted to its boxes on the validation renders against the renderer's
truth boxes (``benchmarks/people_box_height.py``, its JSON in
``benchmarks/results/people_box_height.json``: the detected box's height minus the expected one
at its own foot ray, robust σ per height bin, ``σ² = a² + c² h²`` by non-negative least squares):
at 1920×1080 no floor and 17.7 % of the height, at 960×540 0.24 px and 14.9 % (the detector sees
both at 960 px wide); the defaults take the larger of each, rounded up: 0.25 px and 18 %. The
truth boxes themselves spread 0.15–0.7 px (σ) about the upright model facing the camera, so
nearly all of it is the detector's.
The third term is the spread of body heights across the crew
(:data:`~patriot.geometry.ground_point.PERSON_HEIGHT_SIGMA_M`). ``tolerance_sigma`` 3 passes every
matched true person box of those renders at the fitted σ. A box is judged only when both
its top and bottom are its own (not cut by the image border or, where labels tell it, an
occluder): a person whose feet or head are cut off has a short box for a reason the height cannot
tell. A detector's box says nothing of occluders, so a person half hidden behind an aircraft or a
tractor is judged on what shows: a box much shorter than a person there is dropped, as its foot
ray would land beyond him.

Boxes are [x0, y0, x1, y1] in pixels (SPEC 1 convention), deck points in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from patriot.errors import PatriotError
from patriot.geometry.camera import Camera, pixel_rays, project_points
from patriot.geometry.ground_point import (
    PERSON_FOOTPRINT_RADIUS_M,
    PERSON_HEIGHT_M,
    PERSON_HEIGHT_SIGMA_M,
    BoxEnds,
    ends_inside_image,
    foot_point,
)

RING_POINTS = 16  # points on each of the body's foot and head circles


def expected_person_height_px(
    camera: Camera,
    foot_px: np.ndarray,
    *,
    height_m: float = PERSON_HEIGHT_M,
    footprint_radius_m: float = PERSON_FOOTPRINT_RADIUS_M,
) -> np.ndarray:
    """(n,) image heights in pixels of upright bodies whose boxes' foot points are ``foot_px``
    (n, 2): each body a vertical cylinder of radius ``footprint_radius_m`` and ``height_m`` tall
    whose near edge (toward the camera, along the foot ray's azimuth) stands where the foot ray
    meets the deck, as :func:`patriot.geometry.ground_point.place_upright` models a box; its
    height is the span of image rows over :data:`RING_POINTS` points on each of its foot and head
    circles (so the body's width counts where the image's verticals lean, toward its edges). NaN
    where the foot ray misses the deck in front of the camera or a point lies behind it."""
    foot_px = np.asarray(foot_px, dtype=float).reshape(-1, 2)
    if len(foot_px) == 0:
        return np.zeros(0)
    centre, directions = pixel_rays(camera, foot_px)
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = -centre[2] / directions[:, 2]
    hits = np.isfinite(reach) & (reach > 0.0)
    near = centre + np.where(hits, reach, np.nan)[:, None] * directions
    horizontal = near[:, :2] - centre[:2]
    horizontal /= np.maximum(np.linalg.norm(horizontal, axis=1, keepdims=True), 1e-12)
    middle = near[:, :2] + footprint_radius_m * horizontal  # (n, 2) the body's axis on the deck
    angles = np.linspace(0.0, 2.0 * math.pi, RING_POINTS, endpoint=False)
    ring = footprint_radius_m * np.column_stack([np.cos(angles), np.sin(angles)])  # (k, 2)
    n, k = len(foot_px), len(angles)
    xy = (middle[:, None, :] + ring[None, :, :]).reshape(-1, 2)  # (n·k, 2)
    points = np.concatenate(
        [np.column_stack([xy, np.zeros(n * k)]), np.column_stack([xy, np.full(n * k, height_m)])]
    )
    pixels, depth = project_points(camera, points)
    rows = pixels[:, 1].reshape(2, n, k)
    height = rows.max(axis=(0, 2)) - rows.min(axis=(0, 2))
    valid = hits & np.all(depth.reshape(2, n, k) > 0, axis=(0, 2))
    return np.where(valid, height, np.nan)


# The widest half-extent of a crew member about his centre, metres: the arms' outer edges (the
# renderer's body: a 0.46 m torso with 0.12 m arms beside it), his depth along a camera's line of
# sight when he stands side-on to it.
PERSON_BODY_RADIUS_M = 0.36


@dataclass(frozen=True)
class PersonHeightGate:
    """Whether person boxes are as tall as a person at the range their foot rays give (module
    docstring). ``box_sigma_px`` and ``box_sigma_fraction``: the 1σ of a true person box's height
    about the model, pixels and share of the expected height; ``tolerance_sigma``: how many σ a
    box may be off; the body's ``height_m`` and ``height_sigma_m``, and its half-depth along the
    line of sight, from ``footprint_radius_m`` (facing the camera) to ``body_radius_m``
    (side-on), metres."""

    box_sigma_px: float = 0.25
    box_sigma_fraction: float = 0.18
    tolerance_sigma: float = 3.0
    height_m: float = PERSON_HEIGHT_M
    height_sigma_m: float = PERSON_HEIGHT_SIGMA_M
    footprint_radius_m: float = PERSON_FOOTPRINT_RADIUS_M
    body_radius_m: float = PERSON_BODY_RADIUS_M

    def __post_init__(self) -> None:
        values = (self.box_sigma_px, self.box_sigma_fraction, self.height_sigma_m, self.footprint_radius_m)
        if not all(math.isfinite(v) and v >= 0.0 for v in values):
            raise PatriotError("person height gate: sigmas and footprint radius must be numbers >= 0")
        if not (math.isfinite(self.body_radius_m) and self.body_radius_m >= self.footprint_radius_m):
            raise PatriotError("person height gate: body_radius_m must be a number >= footprint_radius_m")
        if not (math.isfinite(self.height_m) and self.height_m > 0.0):
            raise PatriotError(f"person height gate: height_m {self.height_m!r} must be > 0")
        if not (math.isfinite(self.tolerance_sigma) and self.tolerance_sigma > 0.0):
            raise PatriotError(f"person height gate: tolerance_sigma {self.tolerance_sigma!r} must be > 0")

    def expected(self, camera: Camera, boxes: np.ndarray, radius_m: float | None = None) -> np.ndarray:
        """(n,) expected pixel heights of boxes (n, 4) for a body whose half-depth along the line
        of sight is ``radius_m`` (default ``footprint_radius_m``; NaN: the foot ray misses the deck)."""
        boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
        feet = np.array([foot_point(b) for b in boxes]).reshape(-1, 2)
        radius = self.footprint_radius_m if radius_m is None else radius_m
        return expected_person_height_px(camera, feet, height_m=self.height_m, footprint_radius_m=radius)

    def expected_range(self, camera: Camera, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((n,), (n,)) the least and the most expected pixel heights of boxes (n, 4), over the
        body's half-depths from ``footprint_radius_m`` to ``body_radius_m`` (they differ where a
        camera looks steeply down on the body; NaN: the foot ray misses the deck)."""
        narrow = self.expected(camera, boxes)
        wide = self.expected(camera, boxes, self.body_radius_m)
        return np.minimum(narrow, wide), np.maximum(narrow, wide)

    def sigma_px(self, expected_px: np.ndarray) -> np.ndarray:
        """(n,) the 1σ in pixels of a true person box's height about ``expected_px`` (n,)."""
        h = np.asarray(expected_px, dtype=float)
        relative2 = self.box_sigma_fraction**2 + (self.height_sigma_m / self.height_m) ** 2
        return np.sqrt(self.box_sigma_px**2 + relative2 * h**2)

    def z_from_heights(self, height_px: np.ndarray, low_px: np.ndarray, high_px: np.ndarray) -> np.ndarray:
        """(n,) how many σ box heights (n,) lie outside their expected ranges [low, high] (n,):
        (height − low) / σ(low) below, (height − high) / σ(high) above, 0 inside."""
        height = np.asarray(height_px, dtype=float)
        below = (height - low_px) / self.sigma_px(low_px)
        above = (height - high_px) / self.sigma_px(high_px)
        return np.where(height < low_px, below, np.where(height > high_px, above, 0.0 * below))

    def z_scores(self, camera: Camera, boxes: np.ndarray) -> np.ndarray:
        """(n,) how many σ the heights of boxes (n, 4) lie outside their expected ranges
        (:meth:`z_from_heights`; NaN: the foot ray misses)."""
        boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
        low, high = self.expected_range(camera, boxes)
        return self.z_from_heights(boxes[:, 3] - boxes[:, 1], low, high)

    def plausible(self, camera: Camera, box: np.ndarray, ends: BoxEnds | None = None) -> bool:
        """Whether one box (4,) may be a person: True when its top or bottom is not its own
        (``ends``; default: the edges inside the image), else whether its height is within
        ``tolerance_sigma`` σ of the expected range (False where its foot ray misses the deck)."""
        ends = ends or ends_inside_image(np.asarray(box, dtype=float), camera)
        if not (ends.top and ends.bottom):
            return True
        z = float(self.z_scores(camera, box)[0])
        return bool(math.isfinite(z) and abs(z) <= self.tolerance_sigma)
