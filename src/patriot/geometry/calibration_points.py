"""Calibration point files: known deck points and where one camera image shows them.

A points file is CSV with a header naming at least the columns ``x,y,z,u,v`` (any order; extra
columns such as a ``label`` are kept out of the way): x, y, z in deck metres (SPEC 1), u, v in pixels
(pixel (0, 0) is the centre of the top-left pixel). Blank lines and lines starting with ``#`` are
skipped. Example::

    # bow catapult 1 start, island corner, ...
    x,y,z,u,v
    301.5,12.0,0.0,512.3,601.8
    206.0,-23.0,25.0,1610.0,88.5
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from patriot.errors import PatriotError
from patriot.geometry.camera import Camera, in_image, project_points
from patriot.io import atomic_open

COLUMNS = ("x", "y", "z", "u", "v")


@dataclass
class CalibrationPoints:
    """Rows of a points file.

    points_deck: (n, 3) deck metres; pixels: (n, 2) pixels; lines: (n,) 1-based line numbers in the
    file (for messages that name a row); source: the file name.
    """

    points_deck: np.ndarray
    pixels: np.ndarray
    lines: np.ndarray
    source: str

    def labels(self) -> list[str]:
        """One label per row, ``"FILE: line N"``, for error messages."""
        return [f"{self.source}: line {int(n)}" for n in self.lines]


def read_points_csv(path: str | Path) -> CalibrationPoints:
    """Read a points file; any malformed row is a one-line :class:`PatriotError` naming its line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise PatriotError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PatriotError(f"{path}: cannot read as text ({exc})") from None
    header: list[str] | None = None
    rows: list[list[float]] = []
    lines: list[int] = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        fields = [field.strip() for field in next(csv.reader([line]))]
        if header is None:
            header = [name.lower() for name in fields]
            missing = [name for name in COLUMNS if name not in header]
            if missing:
                raise PatriotError(
                    f"{path}: line {number}: header must name the columns x,y,z,u,v "
                    f"(missing {','.join(missing)}; got {','.join(fields)})"
                )
            duplicated = sorted({name for name in header if header.count(name) > 1})
            if duplicated:
                raise PatriotError(f"{path}: line {number}: column {duplicated[0]!r} appears twice")
            continue
        if len(fields) != len(header):
            raise PatriotError(f"{path}: line {number}: expected {len(header)} fields, got {len(fields)}")
        values = []
        for name in COLUMNS:
            field = fields[header.index(name)]
            try:
                value = float(field)
            except ValueError:
                raise PatriotError(f"{path}: line {number}: {name} is not a number ({field!r})") from None
            if not math.isfinite(value):
                raise PatriotError(f"{path}: line {number}: {name} is not a finite number ({field!r})")
            values.append(value)
        rows.append(values)
        lines.append(number)
    if header is None:
        raise PatriotError(f"{path}: empty file (expected a header x,y,z,u,v and one row per point)")
    if not rows:
        raise PatriotError(f"{path}: no points after the header")
    table = np.array(rows, dtype=float)
    return CalibrationPoints(table[:, :3], table[:, 3:], np.array(lines, dtype=int), str(path))


def write_points_csv(path: str | Path, points_deck: np.ndarray, pixels: np.ndarray) -> None:
    """Write (n, 3) deck points and (n, 2) pixels as a points file, atomically."""
    points_deck = np.asarray(points_deck, dtype=float).reshape(-1, 3)
    pixels = np.asarray(pixels, dtype=float).reshape(-1, 2)
    with atomic_open(path) as handle:
        handle.write(",".join(COLUMNS) + "\n")
        for row in np.hstack([points_deck, pixels]).tolist():  # Python floats: repr keeps every digit
            handle.write(",".join(map(repr, row)) + "\n")


def sample_calibration_points(
    camera: Camera,
    rng: np.random.Generator,
    n: int = 30,
    *,
    deck_outline: np.ndarray | None = None,
    elevated_fraction: float = 0.5,
    elevated_z: tuple[float, float] = (2.0, 25.0),
    min_depth: float = 5.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Synthetic, noise-free correspondences for ``camera``: (n, 3) deck points and (n, 2) pixels.

    Points lie over the deck (``deck_outline`` (m, 2), default the shipped deck): a share
    ``1 - elevated_fraction`` on the deck surface z = 0, the rest at a height drawn from
    ``elevated_z`` metres (as on aircraft, the island, cranes), so that they are not coplanar. Only
    points at least ``min_depth`` metres in front of the camera that land inside the image, with and
    without the distortion, are kept.
    """
    from matplotlib.path import Path as PolygonPath

    if deck_outline is None:
        from patriot.assets import load_deck

        deck_outline = load_deck().outline
    outline = PolygonPath(np.asarray(deck_outline, dtype=float))
    low, high = outline.vertices.min(axis=0), outline.vertices.max(axis=0)
    pinhole_camera = replace(camera, dist=np.zeros(5))
    n_elevated = round(n * elevated_fraction)
    kept: list[np.ndarray] = []
    for count, elevated in ((n - n_elevated, False), (n_elevated, True)):
        found = np.zeros((0, 3))
        for _ in range(200):
            if len(found) >= count:
                break
            xy = rng.uniform(low, high, size=(20 * count + 20, 2))
            z = rng.uniform(*elevated_z, size=len(xy)) if elevated else np.zeros(len(xy))
            candidates = np.column_stack([xy, z])[outline.contains_points(xy)]
            pixels, depth = project_points(camera, candidates)
            pinhole, _ = project_points(pinhole_camera, candidates)
            # In the image with and without distortion: beyond the field of view the distortion
            # polynomial folds points back into the image, which no lens does.
            visible = in_image(camera, pixels, depth) & in_image(camera, pinhole) & (depth >= min_depth)
            found = np.vstack([found, candidates[visible]])
        if len(found) < count:
            raise PatriotError(f"camera {camera.name!r}: sees too little of the deck to sample {n} points")
        kept.append(found[:count])
    points = np.vstack(kept)[rng.permutation(n)]
    return points, project_points(camera, points)[0]
