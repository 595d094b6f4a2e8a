"""The coverage map (``coverage.png``): the deck from above, bow to the right, port up.

Top panel: how many cameras see each cell (0 red, 1 orange, 2 light green, 3+ dark green);
bottom panel: the aircraft's length in pixels (broadside) in the cell's best camera, on a log
scale. Both show the deck outline, the island footprint and each camera's position with an arrow
along its viewing direction. Drawn with matplotlib's Agg canvas and written atomically.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from patriot.assets import Deck
from patriot.geometry.camera import Camera
from patriot.geometry.coverage import Coverage
from patriot.io import atomic_open

COUNT_COLOURS = ("#d7301f", "#fc8d59", "#a6d96a", "#1a9641")  # 0, 1, 2, 3+ cameras
ARROW_M = 25.0  # length of a camera's viewing-direction arrow on the map


def _deck_overlay(axes, deck: Deck, cameras: Sequence[Camera]) -> None:
    axes.add_patch(Polygon(deck.outline, closed=True, fill=False, edgecolor="black", linewidth=0.8))
    axes.add_patch(Polygon(deck.island_footprint, closed=True, facecolor="#555555", edgecolor="black"))
    for camera in cameras:
        centre = camera.center
        forward = camera.R[2, :2]
        norm = np.linalg.norm(forward)
        axes.plot(centre[0], centre[1], "k^", markersize=4)
        if norm > 1e-9:
            tip = ARROW_M * forward / norm
            axes.arrow(centre[0], centre[1], tip[0], tip[1], width=0.4, head_width=2.5, color="black")
            axes.annotate(
                camera.name,
                (centre[0] + tip[0], centre[1] + tip[1]),
                fontsize=6,
                ha="center",
                va="bottom" if tip[1] >= 0 else "top",
            )
    axes.set_aspect("equal")
    axes.set_xlabel("x (m, to the bow)")
    axes.set_ylabel("y (m, to port)")


def write_coverage_map(
    path: str | Path, coverage: Coverage, deck: Deck, cameras: Sequence[Camera], *, title: str
) -> None:
    """Draw ``coverage`` of ``deck`` by ``cameras`` into the PNG ``path``."""
    grid = coverage.grid
    count = np.where(grid.on_deck, np.minimum(coverage.count, 3), np.nan).astype(float)
    pixels = coverage.best("pixels_broadside")
    figure = Figure(figsize=(13, 7.5), layout="constrained")
    top, bottom = figure.subplots(2, 1)
    extent = grid.extent()
    image = top.imshow(
        count,
        origin="lower",
        extent=extent,
        cmap=ListedColormap(COUNT_COLOURS),
        norm=BoundaryNorm([-0.5, 0.5, 1.5, 2.5, 3.5], 4),
        interpolation="nearest",
    )
    bar = figure.colorbar(image, ax=top, ticks=[0, 1, 2, 3], shrink=0.8)
    bar.ax.set_yticklabels(["0", "1", "2", "3+"])
    bar.set_label("cameras that see the cell")
    top.set_title(title, fontsize=9)
    _deck_overlay(top, deck, cameras)
    finite = pixels[np.isfinite(pixels)]
    if len(finite):
        norm = LogNorm(vmin=max(1.0, float(finite.min())), vmax=max(2.0, float(finite.max())))
        shown = bottom.imshow(
            pixels, origin="lower", extent=extent, cmap="viridis", norm=norm, interpolation="nearest"
        )
        bar = figure.colorbar(shown, ax=bottom, shrink=0.8)
        bar.set_label(f"{coverage.aircraft_class} length, px (best camera)")
    bottom.set_title(
        f"pixels on target: the {coverage.length_m:g} m {coverage.aircraft_class} broadside in the "
        "camera that shows it largest (blank: no camera)",
        fontsize=9,
    )
    _deck_overlay(bottom, deck, cameras)
    for axes in (top, bottom):
        axes.set_xlim(extent[0] - 5, extent[1] + 5)
        axes.set_ylim(extent[2] - 5, extent[3] + 5)
    FigureCanvasAgg(figure)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    with atomic_open(path, "wb") as handle:
        handle.write(buffer.getvalue())
