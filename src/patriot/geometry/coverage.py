"""Which cameras see which part of the deck, and how large an aircraft looks there.

The deck is cut into square cells (:class:`DeckGrid`). A camera **sees** a cell when the cell's
centre (on the deck, z = 0) projects inside its image, lies in front of it and within its lens's
field, and the segment from the camera centre to it crosses no occluder (triangles in the deck
frame, e.g. the island).

Where a camera sees a cell, the size of an aircraft there is measured by the image of a
horizontal segment of the aircraft's length lying on the deck at the cell, through the local
Jacobian J (2 × 2, pixels per metre) of the projection at the cell: the length in pixels along a
heading d (a unit deck vector) is L·|J d|, so its largest value over headings (**broadside**) is
L·σ_max(J) and its smallest (**end-on**, the heading pointing along the line of sight) is
L·σ_min(J). Linearised: over a 17 m aircraft 50 m or more from the camera the projection's
curvature changes the length by a few per cent at most.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.path import Path as PolygonPath

from patriot.geometry.camera import (
    Camera,
    deck_to_camera,
    in_image,
    pixel_rays,
    project_points,
    undistort_pixels,
)
from patriot.geometry.occlusion import segments_blocked

JACOBIAN_STEP_M = 0.01  # central differences of the projection: exact for the affine part, and the
# second-order error at 0.01 m is ~1e-8 of the result for any camera a metre or more away
IMAGE_SAMPLES = 20_000  # pixels sampled per image for the shares of deck, island and the rest
FIELD_MARGIN = 1e-3  # relative: the border's radius is sampled, a point just inside a corner stays in
FAR_M = 5_000.0  # how far a ray that misses the deck is followed to test the occluders


@dataclass(frozen=True)
class DeckGrid:
    """Square cells over the deck. Cell (j, i) covers x in [x0 + i·cell_m, x0 + (i+1)·cell_m) and
    y in [y0 + j·cell_m, …): rows run along +y (port), columns along +x (bow); metres.

    on_deck: (ny, nx) bool, the cell's centre lies on the deck where an asset can stand (inside
    the outline, off the island).
    """

    cell_m: float
    x0: float
    y0: float
    on_deck: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx)."""
        return self.on_deck.shape

    @property
    def cell_area_m2(self) -> float:
        return self.cell_m * self.cell_m

    def centres(self) -> np.ndarray:
        """(ny, nx, 2) cell centres (x, y), metres."""
        ny, nx = self.shape
        xs = self.x0 + (np.arange(nx) + 0.5) * self.cell_m
        ys = self.y0 + (np.arange(ny) + 0.5) * self.cell_m
        gx, gy = np.meshgrid(xs, ys)
        return np.stack([gx, gy], axis=-1)

    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the grid's edges, metres (matplotlib's ``extent``)."""
        ny, nx = self.shape
        return (self.x0, self.x0 + nx * self.cell_m, self.y0, self.y0 + ny * self.cell_m)


def deck_grid(outline: np.ndarray, cell_m: float, on_deck: Callable[[np.ndarray], np.ndarray]) -> DeckGrid:
    """The grid of ``cell_m`` cells over the bounding box of the deck ``outline`` (n, 2), with
    ``on_deck`` ((m, 2) points → (m,) bool) marking the cells where an asset can stand."""
    if not cell_m > 0 or not math.isfinite(cell_m):
        raise ValueError(f"cell size must be a positive number of metres, got {cell_m}")
    lo, hi = np.floor(outline.min(axis=0)), np.ceil(outline.max(axis=0))
    nx, ny = (math.ceil((h - low) / cell_m) for low, h in zip(lo, hi, strict=True))
    probe = DeckGrid(cell_m, float(lo[0]), float(lo[1]), np.zeros((ny, nx), dtype=bool))
    mask = np.asarray(on_deck(probe.centres().reshape(-1, 2)), dtype=bool).reshape(ny, nx)
    return DeckGrid(cell_m, probe.x0, probe.y0, mask)


@dataclass(frozen=True)
class CameraCoverage:
    """One camera over the deck grid.

    sees: (ny, nx) bool, on-deck cells the camera sees (in the image, in front, not hidden);
    pixels_broadside, pixels_end_on: (ny, nx) the aircraft's length in pixels at its best and worst
    heading for this camera, NaN where it does not see the cell; image_deck_share,
    image_island_share: fractions of the image showing visible deck and the occluders (the rest
    is sea, sky and hull).
    """

    name: str
    sees: np.ndarray
    pixels_broadside: np.ndarray
    pixels_end_on: np.ndarray
    image_deck_share: float
    image_island_share: float


def lens_field_radius(camera: Camera, samples_per_edge: int = 64) -> float:
    """The largest undistorted normalized radius (√(x² + y²) of x_cam / z_cam) of the image's
    border pixels. A point farther off axis is outside the field of view even where the
    distortion polynomial, which turns back beyond the lens's field, maps it into the image."""
    if not camera.dist.any():
        return math.inf
    w, h = camera.width - 0.5, camera.height - 0.5
    edge = np.linspace(0.0, 1.0, samples_per_edge)
    border = np.concatenate(
        [
            np.column_stack([-0.5 + edge * (w + 0.5), np.full_like(edge, -0.5)]),
            np.column_stack([-0.5 + edge * (w + 0.5), np.full_like(edge, h)]),
            np.column_stack([np.full_like(edge, -0.5), -0.5 + edge * (h + 0.5)]),
            np.column_stack([np.full_like(edge, w), -0.5 + edge * (h + 0.5)]),
        ]
    )
    return float(np.linalg.norm(undistort_pixels(camera, border), axis=1).max())


def in_view(camera: Camera, points_deck: np.ndarray) -> np.ndarray:
    """(n,) bool: the (n, 3) deck points project inside the image, in front of the camera and
    within the lens's field (see :func:`lens_field_radius`)."""
    pixels, depth = project_points(camera, points_deck)
    visible = in_image(camera, pixels, depth)
    if camera.dist.any() and visible.any():
        cam = deck_to_camera(camera, points_deck[visible])
        radius = np.linalg.norm(cam[:, :2] / cam[:, 2:], axis=1)
        visible[visible] = radius <= lens_field_radius(camera) * (1 + FIELD_MARGIN)
    return visible


def pixel_scale(camera: Camera, points_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m,) largest and (m,) smallest image length in pixels of a 1 m deck segment at each of the
    (m, 2) deck points, over all headings: the singular values of the projection's 2 × 2 Jacobian."""
    points_xy = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    h = JACOBIAN_STEP_M
    columns = []
    for axis in (0, 1):
        step = np.zeros(3)
        step[axis] = h
        on_deck = np.column_stack([points_xy, np.zeros(len(points_xy))])
        plus, _ = project_points(camera, on_deck + step)
        minus, _ = project_points(camera, on_deck - step)
        columns.append((plus - minus) / (2 * h))
    jacobian = np.stack(columns, axis=-1)  # (m, 2, 2): d(u, v) / d(x, y)
    singular = np.linalg.svd(jacobian, compute_uv=False) if len(points_xy) else np.zeros((0, 2))
    return singular[:, 0], singular[:, 1]


def image_shares(
    camera: Camera, outline: np.ndarray, occluders: np.ndarray, samples: int = IMAGE_SAMPLES
) -> tuple[float, float]:
    """Fractions of ``camera``'s image that show the deck (inside ``outline`` (n, 2), not hidden)
    and the occluders (t, 3, 3), from about ``samples`` pixels on a regular grid."""
    stride = max(1, math.ceil(math.sqrt(camera.width * camera.height / samples)))
    us, vs = np.meshgrid(
        np.arange(stride / 2, camera.width, stride), np.arange(stride / 2, camera.height, stride)
    )
    pixels = np.column_stack([us.ravel(), vs.ravel()]) - 0.5  # SPEC 1: pixel centres at integers
    origin, directions = pixel_rays(camera, pixels)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -origin[2] / directions[:, 2]
    meets_deck_plane = np.isfinite(s) & (s > 0)
    s = np.where(meets_deck_plane, s, FAR_M)
    ends = origin + s[:, None] * directions
    hidden = segments_blocked(origin, ends, occluders)
    on_deck = meets_deck_plane & PolygonPath(outline).contains_points(ends[:, :2])
    return float(np.mean(on_deck & ~hidden)), float(np.mean(hidden))


def camera_coverage(
    camera: Camera, grid: DeckGrid, occluders: np.ndarray, length_m: float, outline: np.ndarray
) -> CameraCoverage:
    """What ``camera`` sees of ``grid`` past the ``occluders`` (t, 3, 3), and how many pixels an
    aircraft ``length_m`` long covers where it does."""
    centres = grid.centres().reshape(-1, 2)
    index = np.flatnonzero(grid.on_deck.ravel())
    points = np.column_stack([centres[index], np.zeros(len(index))])
    visible = in_view(camera, points)
    visible[visible] = ~segments_blocked(camera.center, points[visible], occluders)
    seen = index[visible]
    broadside, end_on = pixel_scale(camera, centres[seen])
    sees = np.zeros(grid.on_deck.size, dtype=bool)
    sees[seen] = True
    wide, narrow = np.full(grid.on_deck.size, np.nan), np.full(grid.on_deck.size, np.nan)
    wide[seen], narrow[seen] = length_m * broadside, length_m * end_on
    deck_share, island_share = image_shares(camera, outline, occluders)
    return CameraCoverage(
        camera.name,
        sees.reshape(grid.shape),
        wide.reshape(grid.shape),
        narrow.reshape(grid.shape),
        deck_share,
        island_share,
    )


@dataclass(frozen=True)
class Coverage:
    """A rig over the deck grid: every camera's :class:`CameraCoverage` and the totals.

    length_m: the aircraft length the pixel sizes are for (metres), of ``aircraft_class``.
    """

    grid: DeckGrid
    cameras: tuple[CameraCoverage, ...]
    aircraft_class: str
    length_m: float

    @property
    def count(self) -> np.ndarray:
        """(ny, nx) int: how many cameras see each cell (0 off the deck)."""
        return np.sum([c.sees for c in self.cameras], axis=0).astype(int)

    @property
    def best_camera(self) -> np.ndarray:
        """(ny, nx) int: index of the camera that shows the aircraft largest (broadside), -1 where
        no camera sees the cell."""
        stack = np.stack([np.nan_to_num(c.pixels_broadside, nan=-1.0) for c in self.cameras])
        return np.where(self.count > 0, np.argmax(stack, axis=0), -1)

    def best(self, field: str) -> np.ndarray:
        """(ny, nx) ``pixels_broadside`` or ``pixels_end_on`` in each cell's best camera, NaN where
        no camera sees it."""
        best = self.best_camera
        stack = np.stack([getattr(c, field) for c in self.cameras])
        taken = np.take_along_axis(stack, np.clip(best, 0, None)[None], axis=0)[0]
        return np.where(best >= 0, taken, np.nan)


def compute_coverage(
    cameras: Sequence[Camera],
    grid: DeckGrid,
    occluders: np.ndarray,
    *,
    outline: np.ndarray,
    aircraft_class: str,
    length_m: float,
    progress: Callable[[str], None] | None = None,
) -> Coverage:
    """Every camera of ``cameras`` over ``grid``; ``progress`` (if given) is called with each
    camera's name once that camera is done."""
    results = []
    for camera in cameras:
        results.append(camera_coverage(camera, grid, occluders, length_m, outline))
        if progress is not None:
            progress(camera.name)
    return Coverage(grid, tuple(results), aircraft_class, length_m)
