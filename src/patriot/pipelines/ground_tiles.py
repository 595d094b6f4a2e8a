"""A tiled detector pass for the small classes (people, tractors).

The detector sees a 1920×1080 frame at its input size (640×360 for the shipped weights), so a deck
crew member 100 m from the island, about 40 px tall in the frame, is about 13 px tall in the
detector's input. Cutting the frame into ``columns × rows`` overlapping tiles and feeding each
tile at the same input size makes everything in it larger by the frame-to-tile ratio (at 15 %
overlap: 1.85× with 2×2 tiles, 2.7× with 3×3). The aircraft still
come from the full-frame pass: they are large, and a tile would cut them.

Each tile's person and vehicle boxes are shifted back to frame pixels. A box touching a tile edge
that is not a frame edge is dropped: the object is cut there, and the neighbouring tile holds it
whole when it is narrower than the overlap (an object wider than the overlap is large enough for
the full-frame pass, whose people and vehicle boxes are kept too). What is left of the tiles and
the full frame is merged per class with torchvision's ``ops.batched_nms``
(:func:`patriot.pipelines.ground_assets.ground_detections`), so an object seen in two overlapping
tiles, or in a tile and the full frame, keeps its most confident box.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from patriot.errors import PatriotError
from patriot.pipelines.ground_assets import GROUND_CLASSES
from patriot.records import Detections

DEFAULT_OVERLAP = 0.15  # each tile's share shared with its neighbour, along each axis
MAX_TILES_PER_AXIS = 8  # beyond this a tile is smaller than the detector's input (no gain, 64× the cost)
CUT_MARGIN_PX = 2.0  # a box within this of an inner tile edge is taken as cut by it (frame pixels)


@dataclass(frozen=True)
class Tile:
    """One tile of a frame: pixels ``[x0, x1) × [y0, y1)`` (integer columns and rows), and which of
    its edges are inner edges (not on the frame's border)."""

    x0: int
    y0: int
    x1: int
    y1: int
    inner_left: bool
    inner_top: bool
    inner_right: bool
    inner_bottom: bool

    def pixels(self, image: np.ndarray) -> np.ndarray:
        """The tile's (y1 - y0, x1 - x0, ...) view of ``image``."""
        return image[self.y0 : self.y1, self.x0 : self.x1]


@dataclass(frozen=True)
class TileLayout:
    """``columns × rows`` tiles of equal size, each overlapping its neighbour by ``overlap`` of its
    width (height), together covering the frame."""

    columns: int
    rows: int
    overlap: float = DEFAULT_OVERLAP

    def tiles(self, width: int, height: int) -> list[Tile]:
        """The tiles of a ``width × height`` frame, row by row."""
        xs = _spans(width, self.columns, self.overlap)
        ys = _spans(height, self.rows, self.overlap)
        return [
            Tile(x0, y0, x1, y1, i > 0, j > 0, i < len(xs) - 1, j < len(ys) - 1)
            for j, (y0, y1) in enumerate(ys)
            for i, (x0, x1) in enumerate(xs)
        ]


def _spans(length: int, count: int, overlap: float) -> list[tuple[int, int]]:
    """``count`` equal spans [start, end) over ``length`` pixels, neighbours sharing at least
    ``overlap`` of a span: span = length / (count − (count − 1) · overlap), rounded up."""
    if count == 1:
        return [(0, length)]
    size = min(length, math.ceil(length / (count - (count - 1) * overlap)))
    starts = [round(i * (length - size) / (count - 1)) for i in range(count)]
    return [(start, start + size) for start in starts]


def tile_layout(value: object, overlap: float = DEFAULT_OVERLAP) -> TileLayout | None:
    """``ground_tiles`` as given to a pipeline: None (no tiles), a (columns, rows) pair of whole
    numbers from 1 to :data:`MAX_TILES_PER_AXIS` (not both 1), or the text ``"CxR"``; anything
    else is a one-line error."""
    if value is None:
        return None
    pair: object = value
    if isinstance(value, str):
        parts = value.lower().split("x")
        if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
            raise PatriotError(f"ground_tiles {value!r}: give COLUMNSxROWS, e.g. 3x3")
        pair = (int(parts[0]), int(parts[1]))
    if (
        not isinstance(pair, tuple | list)
        or len(pair) != 2
        or not all(isinstance(n, int) and not isinstance(n, bool) for n in pair)
    ):
        raise PatriotError(f"ground_tiles {value!r}: give (columns, rows), two whole numbers, e.g. (3, 3)")
    columns, rows = pair
    if not (1 <= columns <= MAX_TILES_PER_AXIS and 1 <= rows <= MAX_TILES_PER_AXIS) or columns * rows == 1:
        raise PatriotError(
            f"ground_tiles {value!r}: columns and rows must be 1 to {MAX_TILES_PER_AXIS}, not both 1"
        )
    if not 0.0 <= overlap < 1.0:
        raise PatriotError(f"ground_tiles overlap {overlap!r}: must be in [0, 1)")
    return TileLayout(columns, rows, overlap)


def cut_by_tile(boxes: np.ndarray, tile: Tile, margin_px: float = CUT_MARGIN_PX) -> np.ndarray:
    """(n,) bool: which boxes (n, 4) [x0, y0, x1, y1] in frame pixels touch an inner edge of ``tile``."""
    x0, y0, x1, y1 = boxes.T
    return (
        (tile.inner_left & (x0 <= tile.x0 + margin_px))
        | (tile.inner_top & (y0 <= tile.y0 + margin_px))
        | (tile.inner_right & (x1 >= tile.x1 - 1 - margin_px))
        | (tile.inner_bottom & (y1 >= tile.y1 - 1 - margin_px))
    )


def detect_in_tiles(
    images: dict[str, np.ndarray],
    layout: TileLayout,
    detect: Callable[[dict[str, np.ndarray]], dict[str, Detections]],
) -> dict[str, Detections]:
    """Each camera's person and vehicle detections from its tiles, in frame pixels, the boxes cut by
    an inner tile edge dropped (not yet merged across tiles). ``detect`` maps named images to
    their :class:`Detections` in each image's own pixels (all tiles of all cameras in one call,
    so a batching detector runs them as one batch)."""
    tiles = {name: layout.tiles(image.shape[1], image.shape[0]) for name, image in images.items()}
    pieces = {
        f"{name}@{index}": tile.pixels(images[name])
        for name, layout_tiles in tiles.items()
        for index, tile in enumerate(layout_tiles)
    }
    found = detect(pieces)
    out = {}
    for name, layout_tiles in tiles.items():
        boxes, confidence, classes = [np.zeros((0, 4))], [np.zeros(0)], []
        for index, tile in enumerate(layout_tiles):
            piece = found[f"{name}@{index}"]
            ground = piece[np.array([c in GROUND_CLASSES for c in piece.class_names], dtype=bool)]
            shifted = ground.boxes + np.array([tile.x0, tile.y0, tile.x0, tile.y0], dtype=float)
            whole = ~cut_by_tile(shifted, tile)
            boxes.append(shifted[whole])
            confidence.append(ground.confidence[whole])
            classes += [c for c, keep in zip(ground.class_names, whole, strict=True) if keep]
        out[name] = Detections(name, np.concatenate(boxes), np.concatenate(confidence), classes)
    return out


def concatenate(first: Detections, second: Detections) -> Detections:
    """One camera's two sets of detections as one (``first`` 's camera)."""
    return Detections(
        first.camera,
        np.concatenate([first.boxes, second.boxes]),
        np.concatenate([first.confidence, second.confidence]),
        [*first.class_names, *second.class_names],
    )
