"""A camera rig's coverage of the deck: computed on the deck and island files, summarised.

:func:`rig_coverage` runs :func:`patriot.geometry.coverage.compute_coverage` on a deck file (its
outline, the cells where an asset can stand) with the island as the renderer draws it
(``synth.meshes.ship.island_mesh``: the prism on the island footprint, its window bands and the
mast stub) as the only occluder, for an aircraft type's length. :func:`summarise` turns it into
what a person reads: the share of the deck seen by 0, 1, 2 and 3+ cameras, the aircraft's size in
pixels, each camera's share of the image that shows deck, and the weak areas (connected cells seen
by no camera, or by one only), each with its area, place and the deck zones it lies in.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from patriot.assets import Deck, Zone, load_aircraft
from patriot.geometry.camera import Camera
from patriot.geometry.coverage import Coverage, compute_coverage, deck_grid

COUNT_BINS = ("0", "1", "2", "3+")  # the summary's classes of camera count
MIN_REPORTED_AREA_M2 = 10.0  # weak areas smaller than this are counted, not listed one by one
MAX_LISTED_AREAS = 6  # per kind (blind, single camera)
ZONE_SHARE = 0.05  # a zone is named for a weak area when it holds at least this share of it


def island_occluders(deck: Deck) -> np.ndarray:
    """(t, 3, 3) triangles of the island in the deck frame, metres: the renderer's island mesh."""
    from patriot.synth.meshes.ship import island_mesh

    return island_mesh(deck).positions.reshape(-1, 3, 3).astype(float)


def camera_warnings(cameras: Sequence[Camera], deck: Deck) -> list[str]:
    """One line per camera placed where it cannot see the deck: at or below the deck plane, or
    inside the island (every line from it to the deck then passes through a wall)."""
    island = Zone("island", deck.island_footprint)
    warnings = []
    for camera in cameras:
        x, y, z = camera.center
        if z <= 0:
            warnings.append(f"camera {camera.name!r}: its centre is {z:.1f} m, at or below the deck")
        elif z < deck.island_height and island.contains(np.array([[x, y]]))[0]:
            warnings.append(
                f"camera {camera.name!r}: its centre ({x:.1f}, {y:.1f}, {z:.1f}) m is inside the island; "
                "it sees no deck"
            )
    return warnings


def rig_coverage(
    cameras: Sequence[Camera],
    deck: Deck,
    *,
    cell_m: float = 1.0,
    aircraft_class: str = "fa18",
    progress: Callable[[str], None] | None = None,
) -> Coverage:
    """Coverage of ``deck`` by ``cameras`` in ``cell_m`` cells, pixel sizes for ``aircraft_class``."""
    grid = deck_grid(deck.outline, cell_m, deck.stands_on)
    return compute_coverage(
        cameras,
        grid,
        island_occluders(deck),
        outline=deck.outline,
        aircraft_class=aircraft_class,
        length_m=load_aircraft(aircraft_class).length,
        progress=progress,
    )


@dataclass(frozen=True)
class WeakArea:
    """Connected on-deck cells seen by fewer than two cameras (4-connected).

    cameras: how many cameras see its cells (0: blind, 1: one camera only); area_m2; centre (x, y)
    and box (x_min, x_max, y_min, y_max) in deck metres; zones: the deck zones holding at least
    5 % of it, largest share first; seen_by: the camera that sees it, for a single-camera area.
    """

    cameras: int
    area_m2: float
    centre: tuple[float, float]
    box: tuple[float, float, float, float]
    zones: tuple[str, ...]
    seen_by: tuple[str, ...]


@dataclass(frozen=True)
class CameraSummary:
    """One camera: deck area it sees (m²), shares of its image showing deck and island (0 … 1),
    the median aircraft length in pixels (broadside) over the cells it sees (None: sees none)."""

    name: str
    deck_area_m2: float
    image_deck_share: float
    image_island_share: float
    median_pixels_broadside: float | None


@dataclass(frozen=True)
class CoverageSummary:
    """The numbers of a coverage: deck_area_m2 (cells where an asset can stand); area_m2 and share
    by camera count ("0", "1", "2", "3+"); pixels: percentiles ("p5", "median") of the aircraft's
    length in pixels in each cell's best camera, "broadside" and "end_on", over the cells seen;
    the cameras; the weak areas (largest first) and the area of the smaller ones not listed."""

    deck_area_m2: float
    area_m2: dict[str, float]
    share: dict[str, float]
    pixels: dict[str, dict[str, float | None]]
    cameras: tuple[CameraSummary, ...]
    weak_areas: tuple[WeakArea, ...]
    unlisted_weak_area_m2: dict[str, float]

    @property
    def area_two_or_more_m2(self) -> float:
        return self.area_m2["2"] + self.area_m2["3+"]


def _percentiles(values: np.ndarray) -> dict[str, float | None]:
    values = values[np.isfinite(values)]
    if not len(values):
        return {"p5": None, "median": None}
    return {"p5": round(float(np.percentile(values, 5)), 1), "median": round(float(np.median(values)), 1)}


def _weak_areas(coverage: Coverage, deck: Deck, cameras: int) -> tuple[list[WeakArea], float]:
    """The areas seen by exactly ``cameras`` cameras (0 or 1): listed ones, and the rest's m²."""
    grid = coverage.grid
    mask = grid.on_deck & (coverage.count == cameras)
    labels, _ = ndimage.label(mask)
    centres = grid.centres()
    found, rest = [], 0.0
    for index, window in enumerate(ndimage.find_objects(labels), start=1):
        cells = labels[window] == index
        area = float(cells.sum()) * grid.cell_area_m2
        if area < MIN_REPORTED_AREA_M2:
            rest += area
            continue
        points = centres[window][cells]  # (m, 2)
        zone_share = [(float(zone.contains(points).mean()), zone.name) for zone in deck.zones]
        zones = tuple(name for share, name in sorted(zone_share, reverse=True) if share >= ZONE_SHARE)
        seen_by = tuple(c.name for c in coverage.cameras if c.sees[window][cells].any())
        half = grid.cell_m / 2
        found.append(
            WeakArea(
                cameras=cameras,
                area_m2=area,
                centre=(round(float(points[:, 0].mean()), 1), round(float(points[:, 1].mean()), 1)),
                box=(
                    float(points[:, 0].min() - half),
                    float(points[:, 0].max() + half),
                    float(points[:, 1].min() - half),
                    float(points[:, 1].max() + half),
                ),
                zones=zones,
                seen_by=seen_by,
            )
        )
    found.sort(key=lambda area: -area.area_m2)
    for extra in found[MAX_LISTED_AREAS:]:
        rest += extra.area_m2
    return found[:MAX_LISTED_AREAS], rest


def summarise(coverage: Coverage, deck: Deck) -> CoverageSummary:
    """The :class:`CoverageSummary` of ``coverage`` over ``deck`` (the deck it was computed on)."""
    grid = coverage.grid
    counts = coverage.count[grid.on_deck]
    cell = grid.cell_area_m2
    deck_area = float(len(counts)) * cell
    area = {
        "0": float((counts == 0).sum()) * cell,
        "1": float((counts == 1).sum()) * cell,
        "2": float((counts == 2).sum()) * cell,
        "3+": float((counts >= 3).sum()) * cell,
    }
    share = {key: (value / deck_area if deck_area else 0.0) for key, value in area.items()}
    pixels = {
        "broadside": _percentiles(coverage.best("pixels_broadside")[grid.on_deck]),
        "end_on": _percentiles(coverage.best("pixels_end_on")[grid.on_deck]),
    }
    cameras = tuple(
        CameraSummary(
            name=c.name,
            deck_area_m2=float(c.sees.sum()) * cell,
            image_deck_share=c.image_deck_share,
            image_island_share=c.image_island_share,
            median_pixels_broadside=_percentiles(c.pixels_broadside[c.sees])["median"],
        )
        for c in coverage.cameras
    )
    blind, blind_rest = _weak_areas(coverage, deck, 0)
    single, single_rest = _weak_areas(coverage, deck, 1)
    return CoverageSummary(
        deck_area_m2=deck_area,
        area_m2=area,
        share=share,
        pixels=pixels,
        cameras=cameras,
        weak_areas=tuple(blind + single),
        unlisted_weak_area_m2={"0": blind_rest, "1": single_rest},
    )


def format_summary(summary: CoverageSummary, *, title: str) -> str:
    """The summary as one screen of text (about 30 lines); ``title`` names the rig and grid."""
    lines = [title, f"{'cameras':<10}{'area m²':>10}{'share':>9}"]
    for key in COUNT_BINS:
        lines.append(f"{key:<10}{summary.area_m2[key]:>10,.0f}{100 * summary.share[key]:>8.1f}%")
    two = summary.area_two_or_more_m2
    share_two = two / summary.deck_area_m2 if summary.deck_area_m2 else 0.0
    lines.append(f"{'≥ 2':<10}{two:>10,.0f}{100 * share_two:>8.1f}%")
    broadside, end_on = summary.pixels["broadside"], summary.pixels["end_on"]
    if broadside["median"] is not None:
        lines.append(
            f"aircraft length in its best camera: broadside median {broadside['median']:.0f} px "
            f"(5th percentile {broadside['p5']:.0f}), end-on median {end_on['median']:.0f} px "
            f"(5th percentile {end_on['p5']:.0f})"
        )
    lines.append(f"{'camera':<12}{'deck m²':>9}{'image: deck':>13}{'island':>8}{'px':>7}")
    for camera in summary.cameras:
        pixels = "-" if camera.median_pixels_broadside is None else f"{camera.median_pixels_broadside:.0f}"
        lines.append(
            f"{camera.name:<12}{camera.deck_area_m2:>9,.0f}{100 * camera.image_deck_share:>12.0f}%"
            f"{100 * camera.image_island_share:>7.0f}%{pixels:>7}"
        )
    if summary.weak_areas:
        lines.append("weak areas (no camera, or one only; largest first):")
    for area in summary.weak_areas:
        who = "no camera" if area.cameras == 0 else f"only {', '.join(area.seen_by)}"
        x0, x1, y0, y1 = area.box
        where = f"x {x0:.0f}–{x1:.0f}, y {y0:.0f}–{y1:.0f}"
        zones = f"  [{', '.join(area.zones)}]" if area.zones else ""
        lines.append(
            f"  {area.area_m2:>7,.0f} m²  {who:<22} around ({area.centre[0]:.0f}, {area.centre[1]:.0f}), "
            f"{where}{zones}"
        )
    rest = summary.unlisted_weak_area_m2
    if rest["0"] or rest["1"]:
        lines.append(
            f"  and smaller pieces: {rest['0']:,.0f} m² seen by no camera, {rest['1']:,.0f} m² by one only"
        )
    return "\n".join(lines)
