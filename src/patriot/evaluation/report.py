"""The evaluation report: ``report.md``, ``metrics.json`` and ``plots/*.png`` in one folder.

``report.md`` follows the paper's table layout — one row per pipeline and asset: % of frames in
spec, median/p95 distance error, median/p95 angle error, median/p95 time per frame, false
positives per frame — then the published prototype's rows (clearly the paper's numbers on the
paper's data), the tracking metrics, the aircraft type confusion, the per-stage timings, the keypoint pixel errors, the plots.
Every file is written atomically; the plots and ``metrics.json`` first and ``report.md`` last, so a
``report.md`` on disk means the report is complete. Other files in the folder are left alone.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from patriot.evaluation.ground_metrics import GroundClassMetrics
from patriot.evaluation.paper import PAPER_LABEL, PAPER_ROWS
from patriot.evaluation.plots import plot_error_over_time, plot_yaw_histogram
from patriot.evaluation.pose_metrics import AssetMetrics, PipelineResult
from patriot.io import atomic_open, write_json

POSE_COLUMNS = (
    "Pipeline",
    "Asset",
    "Class",
    "Frames",
    "% in spec",
    "% in spec (observable)",
    "Median m",
    "p95 m",
    "Median °",
    "p95 °",
    "Median ms",
    "p95 ms",
    "FP/frame",
)
TRACKING_LABELS = {
    "mota": "MOTA",
    "motp": "MOTP",
    "idf1": "IDF1",
    "num_switches": "ID switches",
    "id_switches": "ID switches",
    "num_false_positives": "FP",
    "num_misses": "Misses",
    "num_fragmentations": "Fragmentations",
}

TYPE_CONFUSION_NOTE = (
    "Time steps by true type (rows) and reported type (columns): per time step every aircraft "
    "estimate is matched to the true aircraft on distance alone (Hungarian, 5 m gate, any type); "
    '"missed": true aircraft with no estimate within the gate; "false aircraft": estimates with no '
    "true aircraft."
)


def format_number(value: float | None, digits: int) -> str:
    """``value`` with ``digits`` decimals, or "—" when it is None or not finite."""
    return "—" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _pose_row(pipeline: str, row: AssetMetrics) -> list[str]:
    return [
        pipeline,
        row.asset_id,
        row.class_name,
        str(row.frames),
        format_number(row.in_spec_pct, 1),
        format_number(row.in_spec_observable_pct, 1),
        format_number(row.distance_median_m, 3),
        format_number(row.distance_p95_m, 3),
        format_number(row.angle_median_deg, 2),
        format_number(row.angle_p95_deg, 2),
        format_number(row.time_median_ms, 1),
        format_number(row.time_p95_ms, 1),
        format_number(row.false_positives_per_frame, 2),
    ]


def pose_table_rows(results: Mapping[str, PipelineResult]) -> list[list[str]]:
    """The pose table's cells: each pipeline's assets, then its pooled "all" row (when > 1 asset)."""
    rows = []
    for pipeline, result in results.items():
        rows.extend(_pose_row(pipeline, row) for row in result.assets.values())
        if len(result.assets) != 1:
            rows.append(_pose_row(pipeline, result.overall))
    return rows


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub-flavoured Markdown table (a "|" inside a cell is escaped)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(cell).replace("|", "\\|") for cell in row) + " |" for row in rows]
    return "\n".join(lines)


def text_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A plain-text table with aligned columns for the terminal."""
    widths = [max(len(str(c)) for c in column) for column in zip(header, *rows, strict=True)]

    def line(cells: Sequence[str]) -> str:
        return "  ".join(
            str(c).ljust(w) if i < 3 else str(c).rjust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        )

    return "\n".join([line(header), "  ".join("-" * w for w in widths), *(line(r) for r in rows)])


GROUND_COLUMNS = (
    "Pipeline",
    "Class",
    "Assets",
    "Frames",
    "% within spec",
    "% within spec (seen)",
    "Median m",
    "p95 m",
    "Median °",
    "p95 °",
    "ID switches",
    "FP/frame",
    "Role frames",
    "Role correct %",
    "Role unknown %",
    "Role wrong %",
)


def ground_table_rows(ground: Mapping[str, Mapping[str, GroundClassMetrics]]) -> list[list[str]]:
    """The people-and-vehicles table's cells: one row per pipeline and class."""
    return [
        [
            pipeline,
            row.class_name,
            str(row.assets),
            str(row.frames),
            format_number(row.within_spec_pct, 1),
            format_number(row.within_spec_seen_pct, 1),
            format_number(row.distance_median_m, 3),
            format_number(row.distance_p95_m, 3),
            format_number(row.heading_median_deg, 1) if row.heading_scored else "not scored",
            format_number(row.heading_p95_deg, 1) if row.heading_scored else "not scored",
            _cell(row.id_switches),
            format_number(row.false_positives_per_frame, 2),
            str(row.role_frames),
            format_number(row.role_correct_pct, 1),
            format_number(row.role_unknown_pct, 1),
            format_number(row.role_wrong_pct, 1),
        ]
        for pipeline, rows in ground.items()
        for row in rows.values()
    ]


def format_ground_table(ground: Mapping[str, Mapping[str, GroundClassMetrics]]) -> str:
    """The people-and-vehicles table of :func:`write_report` as plain text."""
    return text_table(GROUND_COLUMNS, ground_table_rows(ground))


def format_table(results: Mapping[str, PipelineResult]) -> str:
    """The pose table of :func:`write_report` as plain text (what ``patriot demo`` prints)."""
    return text_table(POSE_COLUMNS, pose_table_rows(results))


def paper_table() -> str:
    """The published prototype's rows as a Markdown table."""
    rows = []
    for row in PAPER_ROWS:
        low, high = row.in_spec_pct
        rows.append(
            [
                row.paper_name,
                row.pipeline,
                f"{low:.0f}–{high:.0f}" if low != high else f"{low:.0f}",
                format_number(row.distance_median_m, 1),
                format_number(row.angle_median_deg, 1),
                format_number(row.time_ms, 0),
            ]
        )
    return markdown_table(["Pipeline (paper)", "Ours", "% in spec", "Median m", "Median °", "ms/frame"], rows)


def plain_json(value: Any) -> Any:
    """``value`` with NumPy scalars/arrays made plain and NaN/inf made None, for JSON."""
    if isinstance(value, Mapping):
        return {str(k): plain_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [plain_json(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _cell(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return "—" if value is None else str(value)
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return format_number(float(value), 3)
    return str(value)


def tracking_table(tracking: Mapping[str, Mapping[str, Any]]) -> str:
    """Tracking metrics per pipeline (computed elsewhere, e.g. py-motmetrics) as Markdown."""
    keys: list[str] = []
    for metrics in tracking.values():  # scalar columns only (per-asset detail stays in metrics.json)
        keys += [k for k, v in metrics.items() if k not in keys and not isinstance(v, Mapping | list)]
    order = list(TRACKING_LABELS)
    keys.sort(key=lambda k: order.index(k) if k in order else len(order))
    header = ["Pipeline", *(TRACKING_LABELS.get(k, k) for k in keys)]
    rows = [[name, *(_cell(metrics.get(k)) for k in keys)] for name, metrics in tracking.items()]
    return markdown_table(header, rows)


def keypoint_table(keypoint_errors: Mapping[str, Mapping[str, Any]]) -> str:
    """Per-keypoint pixel error (median / p95 px, and how many truth keypoints were missed)."""
    names: list[str] = []
    for errors in keypoint_errors.values():
        names += [n for n in errors.get("keypoints", {}) if n not in names]
    header = ["Keypoint"]
    for pipeline in keypoint_errors:
        header += [f"{pipeline} median px", f"{pipeline} p95 px", f"{pipeline} missed"]
    rows = []
    for name in [*names, "all"]:
        row = [name]
        for errors in keypoint_errors.values():
            stats = errors.get("all", {}) if name == "all" else errors.get("keypoints", {}).get(name, {})
            row += [
                format_number(stats.get("median_px"), 2),
                format_number(stats.get("p95_px"), 2),
                _cell(stats.get("missed")),
            ]
        rows.append(row)
    return markdown_table(header, rows)


def confusion_table(confusion: Mapping[str, Any]) -> str:
    """One pipeline's aircraft type confusion (a :meth:`TypeConfusion.to_json` record) as Markdown:
    a row per true type (matched time steps by reported type, then the misses), and a last row of
    the false aircraft by reported type."""
    classes = list(confusion["classes"])
    rows = [
        [name, *(str(confusion["counts"][name][other]) for other in classes), str(confusion["missed"][name])]
        for name in classes
    ]
    rows.append(["false aircraft", *(str(confusion["false_aircraft"][name]) for name in classes), ""])
    return markdown_table(["true \\ reported", *classes, "missed"], rows)


def stage_table(results: Mapping[str, PipelineResult]) -> str | None:
    """Median / p95 ms per stage per pipeline, or None when no pipeline reported stages."""
    rows = []
    for pipeline, result in results.items():
        if result.timing is None:
            continue
        for stage, median in result.timing.stages_median_ms.items():
            rows.append(
                [
                    pipeline,
                    stage,
                    format_number(median, 1),
                    format_number(result.timing.stages_p95_ms[stage], 1),
                ]
            )
        rows.append(
            [
                pipeline,
                "total",
                format_number(result.timing.median_ms, 1),
                format_number(result.timing.p95_ms, 1),
            ]
        )
    if not any(row[1] != "total" for row in rows):
        return None
    return markdown_table(["Pipeline", "Stage", "Median ms", "p95 ms"], rows)


def _file_name(*parts: str) -> str:
    return "_".join(re.sub(r"[^A-Za-z0-9.-]+", "-", part) for part in parts) + ".png"


def write_plots(out_dir: Path, results: Mapping[str, PipelineResult]) -> list[str]:
    """Write ``plots/*.png``; returns their paths relative to ``out_dir``."""
    written: list[str] = []
    if not results:
        return written
    settings = next(iter(results.values())).settings
    asset_ids: list[str] = []
    for result in results.values():
        asset_ids += [a for a in result.series if a not in asset_ids]
    for asset_id in asset_ids:
        by_pipeline = {p: r.series[asset_id] for p, r in results.items() if asset_id in r.series}
        name = f"plots/{_file_name('error', asset_id)}"
        plot_error_over_time(out_dir / name, asset_id, by_pipeline, settings["spec_m"], settings["spec_deg"])
        written.append(name)
    for pipeline, result in results.items():
        if any(s.heading_scored for s in result.series.values()):
            name = f"plots/{_file_name('yaw-hist', pipeline)}"
            plot_yaw_histogram(out_dir / name, pipeline, result.yaw_errors_deg(), settings["spec_deg"])
            written.append(name)
    return written


def write_report(
    out_dir: Path,
    results: dict[str, PipelineResult],
    *,
    scenario_name: str,
    tracking: dict[str, dict] | None = None,
    keypoint_errors: dict[str, dict] | None = None,
    type_confusion: dict[str, dict] | None = None,
    notes: list[str] | None = None,
    ground: dict[str, dict[str, GroundClassMetrics]] | None = None,
) -> None:
    """Write ``out_dir/report.md``, ``out_dir/metrics.json`` and ``out_dir/plots/*.png``.

    ``results``: pipeline name → :func:`~patriot.evaluation.pose_metrics.evaluate_poses` result;
    ``tracking``: pipeline name → tracking metrics (MOTA, IDF1, ID switches, ...);
    ``keypoint_errors``: pipeline name →
    :func:`~patriot.evaluation.keypoint_metrics.keypoint_pixel_errors` result; ``type_confusion``:
    pipeline name → :meth:`~patriot.evaluation.type_confusion.TypeConfusion.to_json` record;
    ``notes``: lines added to the report as a list; ``ground``: pipeline name → class →
    :func:`~patriot.evaluation.ground_metrics.evaluate_ground` row (the people and vehicles).
    """
    out_dir = Path(out_dir)
    plots = write_plots(out_dir, results)
    settings = next(iter(results.values())).settings if results else {}
    metrics = {
        "scenario": scenario_name,
        "settings": settings,
        "pipelines": {name: result.to_json() for name, result in results.items()},
        "paper": [
            {
                "paper_name": r.paper_name,
                "pipeline": r.pipeline,
                "in_spec_pct_range": list(r.in_spec_pct),
                "distance_median_m": r.distance_median_m,
                "angle_median_deg": r.angle_median_deg,
                "time_ms": r.time_ms,
            }
            for r in PAPER_ROWS
        ],
        "tracking": tracking,
        "ground": None
        if ground is None
        else {name: {c: row.to_json() for c, row in rows.items()} for name, rows in ground.items()},
        "keypoint_errors": keypoint_errors,
        "type_confusion": type_confusion,
        "notes": list(notes or []),
        "plots": plots,
    }
    write_json(out_dir / "metrics.json", plain_json(metrics))
    with atomic_open(out_dir / "report.md") as handle:
        sections = _markdown_sections(
            results, scenario_name, settings, tracking, keypoint_errors, type_confusion, notes, plots, ground
        )
        for index, section in enumerate(sections):
            handle.write(("\n\n" if index else "") + section)
        handle.write("\n")


def _markdown_sections(
    results: Mapping[str, PipelineResult],
    scenario_name: str,
    settings: Mapping[str, Any],
    tracking: Mapping[str, Mapping[str, Any]] | None,
    keypoint_errors: Mapping[str, Mapping[str, Any]] | None,
    type_confusion: Mapping[str, Mapping[str, Any]] | None,
    notes: Sequence[str] | None,
    plots: Sequence[str],
    ground: Mapping[str, Mapping[str, GroundClassMetrics]] | None = None,
) -> Iterator[str]:
    """The report's Markdown, section by section (written as they come)."""
    spec_m, spec_deg = settings.get("spec_m", 1.0), settings.get("spec_deg", 0.5)
    frames = max((len(r.frames) for r in results.values()), default=0)
    heading = ", ".join(settings.get("heading_classes", [])) or "none"
    yield from [
        f"# Evaluation: {scenario_name}",
        f"{frames} frames, {len(results)} pipeline(s): {', '.join(results) or 'none'}.",
        f"An asset is **in spec** in a frame when its estimate is within {spec_m:g} m and "
        f"{spec_deg:g}° (the heading is scored for the aircraft classes: {heading}; people and "
        "equipment on distance alone; an aircraft estimate without a yaw is out of spec). A missed "
        f"asset is out of spec. Matching per frame: Hungarian on planar distance, "
        f"{settings.get('gate_m', 5.0):g} m gate, same class. Errors: median and 95th percentile over "
        'the matched frames. "% in spec (observable)" counts only the frames where the asset is '
        "observable (e.g. ≥ 6 visible keypoints in some camera). FP/frame: unmatched estimates of the "
        'asset\'s class per frame (all classes in the "all" row). Time: per frame, whole pipeline.',
        "## Pose accuracy (this code on this scenario)",
        markdown_table(POSE_COLUMNS, pose_table_rows(results)),
        f"## {PAPER_LABEL}",
        "For comparison only: the paper's figures for its four pipelines on its own data, with % in "
        'spec as the range over its two aircraft. "—": not given.',
        paper_table(),
    ]
    if tracking:
        yield "## Tracking (deck plane)"
        yield tracking_table(tracking)
    if type_confusion:
        yield "## Aircraft type confusion"
        yield TYPE_CONFUSION_NOTE
        for pipeline, confusion in type_confusion.items():
            yield f"**{pipeline}**"
            yield confusion_table(confusion)
    if ground and any(ground.values()):
        yield "## People and vehicles"
        yield (
            "Per class, over every truth asset and frame: % of frames estimated within spec, "
            f"{spec_m:g} m for a person and {spec_m:g} m and 5° for a vehicle (a missed asset, or "
            'a vehicle without a heading, is out; "seen": over the frames where '
            "some camera has a box of the asset), the median and 95th "
            "percentile of the planar error over the matched frames and of a vehicle's heading "
            "error over those with a heading, the tracks' ID switches "
            "(py-motmetrics, matched within 2 m), unmatched estimates per frame, and for people "
            "whose truth names a jersey colour the share of matched frames whose estimated role "
            "is that colour, unknown, or another colour."
        )
        yield markdown_table(GROUND_COLUMNS, ground_table_rows(ground))
    stages = stage_table(results)
    if stages:
        yield "## Time per stage"
        yield stages
    if keypoint_errors:
        yield "## Keypoint pixel error (against the truth keypoints)"
        yield (
            "Pixel distance of each estimated keypoint to its truth over matched instances where both "
            'exist; "missed": visible truth keypoints the estimate lacked.'
        )
        yield keypoint_table(keypoint_errors)
    if plots:
        yield "## Plots"
        yield from (f"![{Path(p).stem}]({p})" for p in plots)
    if notes:
        yield "## Notes"
        yield "\n".join(f"- {note}" for note in notes)
