"""The coverage file (``coverage.json``, written by ``patriot coverage``): a typed record.

Grids are lists of rows: row j holds the cells with y in [y0 + j·cell_m, y0 + (j+1)·cell_m), from
the starboard edge (lowest y) up; cell i of a row x in [x0 + i·cell_m, …), from the round-down
forward. A cell is null where it is off the deck (outside the outline or on the island); the
pixel grids and ``best_camera`` are also null where no camera sees it. ``seen_by`` holds each
cell's cameras as bits: bit k (value 2**k) set when ``cameras[k]`` sees it. The format is in
docs/coverage.md.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from patriot.errors import PatriotError
from patriot.evaluation.coverage import CoverageSummary
from patriot.geometry.coverage import Coverage
from patriot.io import atomic_open, read_json

FORMAT = "patriot-coverage"
GRIDS = ("count", "seen_by", "best_camera", "pixels_broadside", "pixels_end_on")  # (ny, nx) each
PIXEL_DECIMALS = 1  # pixel sizes are written to 0.1 px
SHARE_DECIMALS = 4  # shares (0 … 1) to 0.01 %

Finite = Annotated[float, Field(allow_inf_nan=False)]
Share = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class GridInfo(_Strict):
    """Where the cells lie: cell size and the corner (x0, y0) of cell (0, 0), metres; nx × ny."""

    cell_m: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
    x0: Finite
    y0: Finite
    nx: Annotated[int, Field(ge=1)]
    ny: Annotated[int, Field(ge=1)]


class CameraEntry(_Strict):
    """One camera: what it sees of the deck (m²), what its image shows, its median pixel size."""

    name: str
    deck_area_m2: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
    image_deck_share: Share
    image_island_share: Share
    median_pixels_broadside: Finite | None


class WeakAreaEntry(_Strict):
    """A connected area seen by no camera (``cameras`` 0) or by one only (1)."""

    cameras: Literal[0, 1]
    area_m2: Finite
    centre: tuple[Finite, Finite]
    box: tuple[Finite, Finite, Finite, Finite]  # x_min, x_max, y_min, y_max
    zones: list[str]
    seen_by: list[str]


class SummaryEntry(_Strict):
    """The summary's numbers (see :class:`patriot.evaluation.coverage.CoverageSummary`)."""

    deck_area_m2: Finite
    area_m2: dict[Literal["0", "1", "2", "3+"], Finite]
    share: dict[Literal["0", "1", "2", "3+"], Share]
    area_two_or_more_m2: Finite
    pixels: dict[Literal["broadside", "end_on"], dict[Literal["p5", "median"], Finite | None]]
    weak_areas: list[WeakAreaEntry]
    unlisted_weak_area_m2: dict[Literal["0", "1"], Finite]


class CoverageFile(_Strict):
    """The whole file; the grids are (ny, nx) lists of rows (see the module docstring)."""

    format: Literal["patriot-coverage"] = FORMAT
    version: Literal[1] = 1
    deck: str
    rig: str  # the camera file or preset it was computed for
    aircraft: str  # the aircraft type the pixel sizes are for (assets/aircraft/<type>.json)
    aircraft_length_m: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
    grid: GridInfo
    cameras: list[CameraEntry]
    summary: SummaryEntry
    count: list[list[int | None]]
    seen_by: list[list[int | None]]
    best_camera: list[list[int | None]]
    pixels_broadside: list[list[float | None]]
    pixels_end_on: list[list[float | None]]

    @model_validator(mode="after")
    def _grids_match(self) -> CoverageFile:
        shape = (self.grid.ny, self.grid.nx)
        for name in GRIDS:
            rows = getattr(self, name)
            if len(rows) != shape[0] or any(len(row) != shape[1] for row in rows):
                raise ValueError(f"{name} must have {shape[0]} rows of {shape[1]} cells (grid.ny × grid.nx)")
        return self

    def count_array(self) -> np.ndarray:
        """(ny, nx) int camera count, -1 off the deck."""
        return np.array([[-1 if c is None else c for c in row] for row in self.count], dtype=int)


def _rows(values: np.ndarray, keep: np.ndarray, cast: type) -> list[list[int | float | None]]:
    return [
        [cast(v) if k else None for v, k in zip(row, keep_row, strict=True)]
        for row, keep_row in zip(values.tolist(), keep.tolist(), strict=True)
    ]


def coverage_file(coverage: Coverage, summary: CoverageSummary, *, deck: str, rig: str) -> CoverageFile:
    """The :class:`CoverageFile` of a computed coverage and its summary."""
    grid = coverage.grid
    on_deck = grid.on_deck
    seen = on_deck & (coverage.count > 0)
    bits = np.zeros(grid.shape, dtype=np.int64)
    for index, camera in enumerate(coverage.cameras):
        bits |= camera.sees.astype(np.int64) << index
    rounded = lambda field: np.round(coverage.best(field), PIXEL_DECIMALS)  # noqa: E731
    return CoverageFile(
        deck=deck,
        rig=rig,
        aircraft=coverage.aircraft_class,
        aircraft_length_m=coverage.length_m,
        grid=GridInfo(cell_m=grid.cell_m, x0=grid.x0, y0=grid.y0, nx=grid.shape[1], ny=grid.shape[0]),
        cameras=[
            CameraEntry(
                **{
                    **vars(c),
                    "image_deck_share": round(c.image_deck_share, SHARE_DECIMALS),
                    "image_island_share": round(c.image_island_share, SHARE_DECIMALS),
                }
            )
            for c in summary.cameras
        ],
        summary=SummaryEntry(
            deck_area_m2=summary.deck_area_m2,
            area_m2=summary.area_m2,
            share=summary.share,
            area_two_or_more_m2=summary.area_two_or_more_m2,
            pixels=summary.pixels,
            weak_areas=[
                WeakAreaEntry(**{**vars(a), "zones": list(a.zones), "seen_by": list(a.seen_by)})
                for a in summary.weak_areas
            ],
            unlisted_weak_area_m2=summary.unlisted_weak_area_m2,
        ),
        count=_rows(coverage.count, on_deck, int),
        seen_by=_rows(bits, on_deck, int),
        best_camera=_rows(coverage.best_camera, seen, int),
        pixels_broadside=_rows(rounded("pixels_broadside"), seen, float),
        pixels_end_on=_rows(rounded("pixels_end_on"), seen, float),
    )


def write_coverage_file(path: str | Path, record: CoverageFile) -> None:
    """Write ``record`` as JSON atomically: the header indented, each grid one row per line."""
    data = record.model_dump(mode="json")
    parts = []
    for key, value in data.items():
        if key in GRIDS:
            rows = ",\n".join(json.dumps(row, separators=(",", ":")) for row in value)
            parts.append(f"{json.dumps(key)}: [\n{rows}\n]")
        else:
            parts.append(f"{json.dumps(key)}: {json.dumps(value, indent=2)}")
    with atomic_open(path) as handle:
        handle.write("{\n" + ",\n".join(parts) + "\n}\n")


def read_coverage_file(path: str | Path) -> CoverageFile:
    """Read and check a coverage file; a bad one is a one-line :class:`PatriotError`."""
    data = read_json(path)
    try:
        return CoverageFile.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(part) for part in first["loc"]) or "the file"
        raise PatriotError(f"{path}: not a coverage file ({where}: {first['msg']})") from None
