"""The report's figures, drawn with matplotlib's Agg canvas (no pyplot, no display, no global state).

- :func:`plot_error_over_time`: one asset's distance and angle error against time for each pipeline
  (like the paper's Figure 16), with the spec lines (1 m, 0.5°), the spans where the asset is not
  observable shaded, and missed frames ticked along the bottom.
- :func:`plot_yaw_histogram`: one pipeline's signed yaw errors, the whole circle and a ±5° zoom.

Every PNG is written atomically through :func:`patriot.io.atomic_open`.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.transforms import blended_transform_factory

from patriot.evaluation.pose_metrics import AssetSeries
from patriot.io import atomic_open

COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf", "#7f7f7f")
LOG_FLOOR = 1e-3  # errors below this (metres or degrees) are drawn at it on the log axes


def save_figure(figure: Figure, path: Path) -> None:
    FigureCanvasAgg(figure)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    with atomic_open(path, "wb") as handle:
        handle.write(buffer.getvalue())


def unobservable_spans(t: np.ndarray, observable: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) times in seconds of each run of frames where ``observable`` is False.

    Each frame covers half the frame step either side, so a single frame gives a visible span.
    """
    t = np.asarray(t, dtype=float)
    hidden = ~np.asarray(observable, dtype=bool)
    if t.size == 0 or not hidden.any():
        return []
    half_step = 0.5 * float(np.median(np.diff(t))) if t.size > 1 else 0.5
    edges = np.flatnonzero(np.diff(np.concatenate([[0], hidden.astype(int), [0]])))
    return [(t[a] - half_step, t[b - 1] + half_step) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def plot_error_over_time(
    path: Path, asset_id: str, series_by_pipeline: Mapping[str, AssetSeries], spec_m: float, spec_deg: float
) -> None:
    """Distance (top) and, for heading-scored assets, angle (bottom) error over time, log scale."""
    first = next(iter(series_by_pipeline.values()))
    panels = [("distance error (m)", "distance_m", spec_m, f"spec {spec_m:g} m")]
    if first.heading_scored:
        panels.append(("angle error (°)", "angle_error_deg", spec_deg, f"spec {spec_deg:g}°"))
    figure = Figure(figsize=(10, 2.6 * len(panels) + 0.9), layout="constrained")
    axes = figure.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    observable = next((s for s in series_by_pipeline.values() if s.observable is not None), None)
    spans = unobservable_spans(observable.t, observable.observable) if observable is not None else []
    for ax, (label, attribute, spec, spec_label) in zip(axes, panels, strict=True):
        for start, end in spans:
            ax.axvspan(start, end, color="0.85", zorder=0, lw=0)
        ax.axhline(spec, color="k", ls="--", lw=1.2, label=spec_label, zorder=3)
        bottom = blended_transform_factory(ax.transData, ax.transAxes)
        for index, (pipeline, series) in enumerate(series_by_pipeline.items()):
            colour = COLOURS[index % len(COLOURS)]
            values = np.maximum(np.asarray(getattr(series, attribute), dtype=float), LOG_FLOOR)
            ax.plot(series.t, values, color=colour, lw=1.0, marker=".", ms=2.5, label=pipeline)
            missed = ~series.matched
            if missed.any():
                ax.plot(
                    series.t[missed],
                    np.full(int(missed.sum()), 0.03 + 0.035 * index),
                    "|",
                    color=colour,
                    ms=6,
                    transform=bottom,
                    clip_on=False,
                )
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(True, which="major", alpha=0.4)
        ax.grid(True, which="minor", alpha=0.12)
    axes[-1].set_xlabel("time (s)")
    handles, labels = [], []
    for ax in axes:
        for handle, text in zip(*ax.get_legend_handles_labels(), strict=True):
            if text not in labels:
                handles.append(handle)
                labels.append(text)
    if spans:
        handles.append(Patch(color="0.85"))
        labels.append("not observable")
    handles.append(Line2D([], [], color="0.3", ls="none", marker="|", ms=8))
    labels.append("missed frame")
    figure.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 7), fontsize=9)
    figure.suptitle(f"{asset_id} ({first.class_name}): pose error over time", fontsize=11)
    save_figure(figure, path)


def plot_yaw_histogram(path: Path, pipeline: str, yaw_errors_deg: np.ndarray, spec_deg: float) -> None:
    """Histogram of signed yaw errors (estimate − truth, degrees): all of (-180, 180] and ±5°."""
    errors = np.asarray(yaw_errors_deg, dtype=float)
    errors = errors[np.isfinite(errors)]
    within = 100.0 * float(np.mean(np.abs(errors) <= spec_deg)) if errors.size else 0.0
    figure = Figure(figsize=(10, 3.6), layout="constrained")
    whole, zoom = figure.subplots(1, 2)
    # 5° bins centred on 0 (the end bins are half width, at the wrap-around).
    whole.hist(errors, bins=np.concatenate([[-180], np.arange(-177.5, 178, 5), [180]]), color=COLOURS[0])
    whole.set_yscale("log")
    whole.set_ylim(bottom=0.8)
    whole.set_xlim(-180, 180)
    whole.set_xticks(np.arange(-180, 181, 45))
    whole.set_title("whole circle, 5° bins (log count)", fontsize=10)
    zoom.hist(errors, bins=np.linspace(-5, 5, 101), color=COLOURS[0])
    zoom.set_xlim(-5, 5)
    zoom.set_title("±5°, 0.1° bins", fontsize=10)
    for ax in (whole, zoom):
        ax.axvline(-spec_deg, color="k", ls="--", lw=1)
        ax.axvline(spec_deg, color="k", ls="--", lw=1, label=f"±{spec_deg:g}° spec")
        ax.set_xlabel("yaw error, estimate − truth (°)")
        ax.set_ylabel("asset-frames")
        ax.grid(True, alpha=0.3)
    zoom.legend(loc="upper right", fontsize=8)
    outside = int(np.count_nonzero(np.abs(errors) > 5))
    figure.suptitle(
        f"{pipeline}: yaw error over {errors.size} matched aircraft-frames; "
        f"{within:.1f}% within ±{spec_deg:g}°, {outside} beyond ±5°",
        fontsize=11,
    )
    save_figure(figure, path)
