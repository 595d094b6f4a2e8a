"""The tables of docs/results.md, each made from committed JSON (see scripts/results_table.py).

Two kinds of source:

- an evaluation report's ``metrics.json`` (written by ``patriot eval DIR --out REPORT_DIR``,
  committed under ``docs/results/``): :func:`eval_table` makes one row per pipeline variant and
  aircraft of every report its globs match, so a new pipeline or variant is a new committed
  report folder, not new code;
- a benchmark's JSON under ``benchmarks/results/`` (written by the ``benchmarks/*.py`` script its
  table names): one function per benchmark, since each file has its own layout.

Every function returns the table as Markdown (lines joined by ``\\n``), with no absolute path or
timestamp in it, so the same committed files give the same text on any machine.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
DOC_RESULTS = ROOT / "docs" / "results"
SCENARIOS = ROOT / "benchmarks" / "scenarios"


def load(path: Path) -> Any:
    """The JSON document at ``path``."""
    return json.loads(path.read_text(encoding="utf-8"))


def benchmark(name: str) -> Any:
    """``benchmarks/results/NAME``'s JSON document."""
    return load(RESULTS / name)


def cell(value: float | None, digits: int) -> str:
    """``value`` with ``digits`` decimals, or "—" when unknown."""
    return "—" if value is None else f"{value:.{digits}f}"


def pair(median: float | None, p95: float | None, digits: int) -> str:
    """The "median / p95" cell, each with ``digits`` decimals."""
    return f"{cell(median, digits)} / {cell(p95, digits)}"


def resolution(name: str) -> str:
    """A resolution name, "960x540", as "960×540"."""
    return name.replace("x", "×")


def markdown(header: Sequence[str], rows: Sequence[Sequence[str]], align: str = "---") -> str:
    """A Markdown table: ``header``'s cells, a rule, then one line per row."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(align for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


# --- evaluation reports -------------------------------------------------------------------------


@dataclass(frozen=True)
class EvalReport:
    """One committed evaluation report: its name (its folder under docs/results/), the folder as
    docs/results.md links to it, and its metrics."""

    name: str  # e.g. "builtin/hrnet"
    folder: str  # e.g. "results/builtin/hrnet": relative to docs/, where results.md links from
    metrics: dict[str, Any]

    @property
    def link(self) -> str:
        """A Markdown link to the report, named by its folder."""
        return f"[{self.name}]({self.folder}/report.md)"


def eval_reports(globs: Sequence[str], root: Path = DOC_RESULTS) -> list[EvalReport]:
    """The reports whose ``metrics.json`` match ``globs`` (relative to ``root``, docs/results/),
    in the order of the globs, each glob's matches sorted by name, none twice. A glob that
    matches nothing is an error: a table must not silently lose its rows."""
    seen: list[Path] = []
    for pattern in globs:
        matches = sorted(root.glob(pattern))
        if not matches:
            raise SystemExit(f"{root.name}/{pattern}: no evaluation report matches")
        seen += [path for path in matches if path not in seen]
    names = [path.parent.relative_to(root).as_posix() for path in seen]
    return [
        EvalReport(name, f"{root.name}/{name}", load(path)) for name, path in zip(names, seen, strict=True)
    ]


def _stages(timing: dict[str, Any]) -> str:
    """The "detector 1114, keypoints 1091, ..." of a report's median stage times (ms), stages
    under half a millisecond left out."""
    stages = timing.get("stages_median_ms") or {}
    return ", ".join(
        f"{name.replace('+', ' + ').replace('_', ' ')} {ms:.0f}"
        for name, ms in stages.items()
        if ms is not None and ms >= 0.5
    )


EVAL_HEADER = (
    "report",
    "pipeline",
    "aircraft",
    "% frames in spec (1 m, 0.5°)",
    "median / p95 distance (m)",
    "median / p95 yaw (°)",
    "false aircraft a step",
    "MOTA / IDF1 / ID switches",
    "ms per time step (its stages)",
)


def eval_table(globs: Sequence[str], root: Path = DOC_RESULTS) -> str:
    """Per pipeline variant of every matched report (in the report's order), one row per
    aircraft; the variant's false aircraft, tracking and time on its first row."""
    rows = []
    for report in eval_reports(globs, root):
        tracking = report.metrics.get("tracking") or {}
        for number, (variant, result) in enumerate(report.metrics["pipelines"].items()):
            overall, timing = result["overall"], result["timing"]
            track = tracking.get(variant)
            for index, (asset, row) in enumerate(result["assets"].items()):
                first = index == 0
                rows.append(
                    (
                        report.link if first and number == 0 else "",
                        f"`{variant}`" if first else "",
                        asset,
                        cell(row["in_spec_pct"], 1),
                        pair(row["distance_median_m"], row["distance_p95_m"], 3),
                        pair(row["angle_median_deg"], row["angle_p95_deg"], 2),
                        cell(overall.get("false_positives_per_frame"), 2) if first else "",
                        (
                            f"{track['mota']:.2f} / {track['idf1']:.2f} / {track['id_switches']}"
                            if first and track
                            else ""
                        ),
                        f"{timing['median_ms']:.0f} ({_stages(timing)})" if first else "",
                    )
                )
    return markdown(EVAL_HEADER, rows)


def paper_table(globs: Sequence[str], root: Path = DOC_RESULTS) -> str:
    """The published prototype's rows as every evaluation report carries them (the first
    matched report's copy): the paper's numbers on the paper's data."""
    (report, *_) = eval_reports(globs, root)
    rows = [
        (
            row["paper_name"],
            f"`{row['pipeline']}`",
            "–".join(f"{pct:g}" for pct in row["in_spec_pct_range"]),
            cell(row["distance_median_m"], 1),
            cell(row["angle_median_deg"], 1),
            cell(row["time_ms"], 0),
        )
        for row in report.metrics["paper"]
    ]
    header = ("published prototype", "PATRIOT's counterpart", "% in spec", "median m", "median °", "ms")
    return markdown(header, rows)


EFFECT_LABELS = {
    "noise": "sensor noise (grey levels)",
    "motion_blur_px": "motion blur (px)",
    "exposure_ev": "exposure (EV)",
    "jpeg_quality": "JPEG quality",
    "calibration_jitter_deg": "calibration error (°)",
    "calibration_jitter_focal": "focal calibration error (fraction)",
}


def effects_table(scenario_files: Sequence[str]) -> str:
    """The camera effects of ``benchmarks/scenarios/`` files, one column per scenario."""
    scenarios = [(name, load(SCENARIOS / name).get("effects", {})) for name in scenario_files]
    rows = [
        (label, *(f"{effects.get(key, 0):g}" for _, effects in scenarios))
        for key, label in EFFECT_LABELS.items()
        if any(effects.get(key) for _, effects in scenarios)
    ]
    return markdown(("effect", *(f"`{name}`" for name, _ in scenarios)), rows)


def ground_table(globs: Sequence[str], root: Path = DOC_RESULTS) -> str:
    """The people and vehicles of every matched report: per pipeline variant and class, the share
    of asset-frames within spec (a person 1 m; a vehicle 1 m and 5°, or 1 m where its heading is
    not scored), over all frames and over those where some camera has a labelled box of it; for
    people, the role's shares of the matched frames (its jersey colour / unknown / another)."""
    rows = []
    for report in eval_reports(globs, root):
        for number, (variant, classes) in enumerate((report.metrics.get("ground") or {}).items()):
            for index, (name, row) in enumerate(classes.items()):
                rows.append(
                    (
                        report.link if number == 0 and index == 0 else "",
                        f"`{variant}`" if index == 0 else "",
                        f"{name} ({row['assets']})",
                        cell(row["within_spec_pct"], 1),
                        cell(row["within_spec_seen_pct"], 1),
                        pair(row["distance_median_m"], row["distance_p95_m"], 3),
                        pair(row["heading_median_deg"], row["heading_p95_deg"], 1)
                        if row["heading_scored"]
                        else "not scored",
                        "—" if row["id_switches"] is None else str(row["id_switches"]),
                        cell(row["false_positives_per_frame"], 2),
                        role_cell(row),
                    )
                )
    header = (
        "report",
        "pipeline",
        "class (assets)",
        "% within spec",
        "% within spec (seen)",
        "median / p95 m",
        "median / p95 heading °",
        "ID switches",
        "false a frame",
        "role % right / unknown / wrong",
    )
    return markdown(header, rows)


def role_cell(row: dict[str, Any]) -> str:
    """A class row's role shares, "right / unknown / wrong" (% of the matched frames whose truth
    names a jersey), or "—" where no estimate carries a role."""
    if not row.get("role_frames"):
        return "—"
    return " / ".join(cell(row[key], 1) for key in ("role_correct_pct", "role_unknown_pct", "role_wrong_pct"))


# --- benchmarks ---------------------------------------------------------------------------------

SOLVER_LABELS = {
    "deck": "`deck`, all cameras",
    "deck-1cam": "`deck`, best camera",
    "pnp-svd": "`pnp-svd`, one camera (paper)",
    "pnp-svd-multi": "`pnp-svd`, fused over cameras",
}


def solvers_table() -> str:
    """``benchmarks/solvers.py``: per keypoint noise and solver, random poses over the deck."""
    data = benchmark("solvers.json")
    rows = []
    for noise, solvers in data["noise"].items():
        for solver, row in solvers.items():
            if not isinstance(row, dict):
                continue  # the count of cases with too few keypoints in view
            rows.append(
                (
                    f"{float(noise.removesuffix('px')):g} px",
                    SOLVER_LABELS.get(solver, f"`{solver}`"),
                    cell(row["in_spec_pct"], 1),
                    pair(row["distance_m"]["median"], row["distance_m"]["p95"], 3),
                    pair(row["yaw_deg"]["median"], row["yaw_deg"]["p95"], 3),
                    cell(row["time_ms_median"], 1),
                )
            )
    header = (
        "noise",
        "solver",
        "% in spec",
        "median / p95 distance (m)",
        "median / p95 yaw (°)",
        "ms per solve",
    )
    return markdown(header, rows)


def solver_batch_table() -> str:
    """``benchmarks/solver_batch.py``: a time step's deck solves batched against one scipy
    ``least_squares`` per problem, by aircraft in view."""
    data = benchmark("solver_batch.json")
    rows = [
        (
            count,
            str(row["keypoint_sets_median"]),
            f"{row['scipy_ms']:.1f}",
            f"{row['batched_ms']:.1f}",
            f"{row['speedup']:.2f}×",
            f"{row['largest_difference']['position_m']:.0e} / {row['largest_difference']['yaw_deg']:.0e}",
        )
        for count, row in sorted(data["aircraft"].items(), key=lambda item: int(item[0]))
    ]
    header = ("aircraft", "keypoint sets", "scipy ms", "batched ms", "speed-up", "largest difference m / °")
    return markdown(header, rows)


def render_table() -> str:
    """``benchmarks/render.py``: the renderer on one deck scene, per resolution."""
    data = benchmark("render.json")
    rows = [
        (
            resolution(name),
            f"{row['render_images_per_s']:.1f}",
            f"{row['dataset_images_per_s']:.1f}",
            f"{row['scene_triangles'] / 1000:.0f}k",
            f"{data['peak_memory_mb']:.0f}",
        )
        for name, row in data["resolutions"].items()
    ]
    header = (
        "resolution",
        "images/s, rendering alone",
        "images/s, with labels and PNG",
        "triangles",
        "peak MB",
    )
    scene = data["scene"]
    caption = (
        f"Scene: {scene['aircraft']} aircraft, {scene['people']} people, {scene['tractors']} tractors; "
        f"load average {data['machine']['load_average_1min_before']:.1f} on {data['machine']['cpus']} cores before the run."
    )
    return markdown(header, rows) + "\n\n" + caption


RUNTIMES = {"onnx": "ONNX Runtime", "torch": "torch"}


def topdown_frame_table() -> str:
    """``benchmarks/topdown.py``: the top-down pipelines' median stage times per camera frame,
    the 7 cameras batched into one detector pass and one camera at a time."""
    data = benchmark("topdown.json")
    rows = []
    for name in ("hrnet", "encdec"):
        for layout in ("one_camera_at_a_time", "batched_cameras"):
            stages = data[name][layout]
            split = ", ".join(
                f"{k.replace('+', ' + ')} {v * 1000:.0f}" for k, v in stages.items() if k != "total"
            )
            rows.append((f"`{name}`", layout.replace("_", " "), f"{stages['total'] * 1000:.0f}", split))
    header = ("pipeline", "detector pass", "ms per camera frame", "its stages (ms)")
    caption = (
        f"{RUNTIMES.get(data['runtime'], data['runtime'])} on {data['threads']} CPU threads, {data['time_steps']} time steps × "
        f"{data['cameras']} cameras, medians; batching the detector runs at "
        f"{data['hrnet']['detector_batching_speedup']:.2f}× the one-camera-at-a-time speed."
    )
    return markdown(header, rows) + "\n\n" + caption


def outline_table() -> str:
    """``benchmarks/outline.py``: true poses pushed off, then refined on the outline alone."""
    data = benchmark("outline.json")
    push = data["push"]
    rows = [
        (
            label,
            cell(row["in_spec_pct"], 1),
            pair(row["median_m"], row["p95_m"], 3),
            pair(row["median_deg"], row["p95_deg"], 2),
        )
        for label, row in (
            (f"true poses pushed {push['m']:g} m / {push['deg']:g}° off", data["pushed"]),
            ("refined on the outline", data["refined"]),
        )
    ]
    header = ("poses", "% in spec", "median / p95 distance (m)", "median / p95 yaw (°)")
    caption = (
        f"{data['time_steps']} time steps, single frames (no tracker); {data['ms_per_aircraft']:.0f} ms an aircraft, "
        f"{data['ms_per_aircraft_view']:.0f} ms an aircraft-camera view; {data['fits_kept_pct']:.0f} % of the fits kept."
    )
    return markdown(header, rows) + "\n\n" + caption


def bottomup_frame_table() -> str:
    """``benchmarks/bottomup.py``: per camera frame, the networks alone and the frame's work
    with 2 and with 40 aircraft in view (seconds), and its growth."""
    data = benchmark("bottomup.json")[0]
    few, many = data["aircraft_in_view_2"], data["aircraft_in_view_40"]
    rows = []
    for label, network, frame in (
        ("`pifpaf` (tracked pipeline)", "pifpaf_network_s", "pifpaf_pipeline"),
        ("`pifpaf` (network + decoding)", "pifpaf_network_s", "pifpaf_frame"),
        ("`higherhrnet` (network + grouping)", "higherhrnet_network_s", "higherhrnet_frame"),
        ("`hrnet` (detector + keypoints)", "detector_network_s", "hrnet_frame"),
        ("`hrnet` with the flip test", "detector_network_s", "hrnet_flip_frame"),
    ):
        growth = data.get(f"{frame}_growth")
        rows.append(
            (
                label,
                f"{data[network]:.2f}",
                f"{data[f'{frame}_{few}_s']:.2f}",
                f"{data[f'{frame}_{many}_s']:.2f}",
                f"{growth:.2f}×" if growth is not None else "—",
            )
        )
    header = ("pipeline", "network s", f"s with {few} aircraft", f"s with {many} aircraft", "growth")
    caption = (
        f"Input {resolution(data['input'])}, {data['threads']} CPU thread, {data['repeats']} repeats; "
        f"load average {data['load_1min_start']:.1f} at the start. The network column is the detector's "
        "for `hrnet`; the outline stage is in none of these."
    )
    return markdown(header, rows) + "\n\n" + caption


def pifpaf_backbones_table() -> str:
    """``benchmarks/pifpaf_backbones.py``: the pifpaf network on each backbone, its validation
    numbers and its network time per camera frame, measured in one run."""
    data = benchmark("pifpaf_backbones.json")
    rows = [
        (
            f"`{row['checkpoint']}`",
            f"{row['backbone']}, fields at stride {row['fields_stride']}",
            resolution(row["input"]),
            f"{row['parameters_m']:.2f}",
            f"{row['network_ms']:.0f} ({row['network_ratio']:.2f}×)",
            f"{row['selection_recall']:.2f}",
            f"{row['selection_false_per_frame']:.2f}",
            f"{row['selection_f1']:.2f}",
            f"{row['px_median']:.1f} / {row['px_p95']:.0f}",
            f"{row['oks_AP']:.3f}",
        )
        for row in data["backbones"]
    ]
    header = (
        "weights",
        "backbone",
        "input",
        "parameters (M)",
        "network ms per frame",
        "recall",
        "false instances a frame",
        "F1",
        "keypoint px median / p95",
        "OKS AP",
    )
    caption = (
        f"Validation on {data['val_frames']} frames of `{data['val']}` at each network's own instance "
        f"selection; times on {data['threads']} CPU thread, median of {data['repeats']} passes taken in "
        f"turns, load average {data['load_1min_start']:.1f} at the start."
    )
    return markdown(header, rows) + "\n\n" + caption


def live_validation_table() -> str:
    """``benchmarks/live.py`` on the live validation clip, with and without the flip test."""
    data = benchmark("live_validation.json")
    rows = [
        (
            variant,
            str(row["steps"]),
            f"{row['processed_hz']:.2f}",
            pair(row["glass_to_board_s"]["p50"], row["glass_to_board_s"]["p95"], 2),
            f"{row['in_spec_pct']['live_processed_steps']:.1f} / {row['in_spec_pct']['offline_same_frames']:.1f}",
        )
        for variant, row in data["compared"].items()
    ]
    header = (
        "variant",
        "steps",
        "steps/s",
        "glass to board p50 / p95 (s)",
        "% in spec live / offline (same frames)",
    )
    return markdown(header, rows)


def runtime_table() -> str:
    """``benchmarks/runtime.py``: per camera frame, torch, ONNX Runtime and the live settings."""
    data = benchmark("runtime.json")
    variants = (("torch", "torch, detector on every camera"), ("onnx", "ONNX Runtime, detector on every camera"),
                ("onnx_live", "`patriot live`'s settings (ONNX Runtime)"))  # fmt: skip
    stages = [k for k in data["torch"] if k != "total"]
    rows = [
        (
            label,
            f"{data[key]['total']:.1f}",
            *(f"{data[key][stage]:.1f}" for stage in stages),
            cell(data["in_spec_pct"].get(key), 1),
        )
        for key, label in variants
    ]
    header = ("variant", "ms per camera frame", *(f"{s.replace('+', ' + ')} ms" for s in stages), "% in spec")
    caption = (
        f"{resolution('x'.join(map(str, data['image_size'])))}, {data['threads']} CPU threads, "
        f"{data['time_steps']} time steps × {data['cameras']} cameras; torch over the live settings "
        f"{data['torch_over_onnx_live']['total']:.2f}×."
    )
    return markdown(header, rows) + "\n\n" + caption


def live_profile_table() -> str:
    """``benchmarks/live_profile.py``: where a live step's time goes, stage by stage (indented
    stages are parts of the one above)."""
    data = benchmark("live_profile.json")
    rows = []
    for name, row in data["stages"].items():
        if name == "pipeline":
            continue  # the sum of the stages below it
        label = f"&nbsp;&nbsp;{name.strip()}" if name.startswith(" ") else name
        rows.append((label, f"{row['share_pct']:.1f} %", f"{row['ms_per_step']:.1f} ms"))
    header = ("stage", "share", "per step")
    load_before, load_after = data["load_average_1min"]
    caption = (
        f"{resolution('x'.join(map(str, data['image_size'])))}, {data['cameras']} cameras, "
        f"{data['time_steps']} time steps, {data['threads']} threads; {data['ms_per_step']:.0f} ms a step; "
        f"load average {load_before:.1f} → {load_after:.1f}."
    )
    return markdown(header, rows, "---:").replace("|---:|", "|---|", 1) + "\n\n" + caption


def jersey_table() -> str:
    """``benchmarks/jersey_roles.py``: each person's labelled box read for its jersey colour."""
    data = benchmark("jersey_roles.json")
    rows = [
        (
            f"`{Path(name).name}`",
            str(row["boxes"]),
            f"{100 * row['correct']:.1f}",
            f"{100 * row['unknown']:.1f}",
            f"{100 * row['wrong']:.1f}",
        )
        for name, row in data.items()
    ]
    return markdown(("dataset", "readings", "% its colour", "% unknown", "% another colour"), rows)


HEADING_LABELS = {
    "outline": "outline fit with the vehicle's mesh, from the hull's pose",
    "joint": "axis, hull fitted to every camera's box",
    "joint_fused_position": "axis, hull fitted to every camera's box, fused position",
    "largest_view": "axis, the largest box alone",
    "joint_cuboid": "axis, a plain cuboid fitted to every box",
}
TRACKED_LABELS = {
    "joint": "tracked from the hull's axis (front from the motion)",
    "outline": "tracked from the outline fit (front from the motion, else the fit's named fronts)",
}


def _heading_row(label: str, row: dict[str, Any]) -> tuple[str, ...]:
    return (
        label,
        str(row["steps"]),
        cell(row["within_1m_5deg_pct"], 1),
        cell(row["heading_reported_pct"], 1),
        cell(row["median_deg"], 2),
        cell(row["p95_deg"], 2),
    )


def vehicle_heading_table(name: str = "vehicle_heading.json") -> str:
    """``benchmarks/vehicle_heading.py`` (its result ``name``): the vehicles' heading per
    estimate, then tracked per vehicle, from the boxes' axis and from the outline fit; the
    outline's named fronts below."""
    data = benchmark(name)
    rows = [
        _heading_row(HEADING_LABELS.get(k, f"axis, `{k}`"), row) for k, row in data["per_frame_axis"].items()
    ]
    for way, tracked in data["tracked"].items():
        rows.append(_heading_row(TRACKED_LABELS.get(way, f"tracked, `{way}`"), tracked["all"]))
        rows += [
            _heading_row(f"&nbsp;&nbsp;`{vehicle}`", row) for vehicle, row in tracked["per_vehicle"].items()
        ]
    fronts = data["outline_fronts"]
    caption = (
        f"The outline fit names the front in {cell(fronts['front_right_pct'], 1)} % of the time steps "
        f"rightly and in {cell(fronts['front_wrong_pct'], 1)} % wrongly (the rest: an axis)."
    )
    header = ("estimate", "steps", "% within 1 m and 5°", "% with a heading", "median °", "p95 °")
    return markdown(header, rows) + "\n\n" + caption


VEHICLE_FRONT_RESULTS = (
    "vehicle_heading.json",
    "vehicle_heading_dusk.json",
    "vehicle_heading_parked_low.json",
    "vehicle_heading_parked_low_1px.json",
    "vehicle_heading_parked_high.json",
    "vehicle_heading_parked_high_1px.json",
)


def _sweep_rows(data: dict, sweep: str, chosen: float) -> list[tuple[str, ...]]:
    """One row per value of ``data``'s ``sweep``: the tracked vehicles within 1 m and 5°, with a
    heading, and with the wrong end in front (``chosen``: the default's value)."""
    rows = []
    for value, result in data[sweep].items():
        row = result["tracked"]["all"] if "tracked" in result else result["all"]
        label = f"{value} (the default)" if math.isclose(float(value), chosen) else value
        rows.append(
            (
                f"`{data['scenario']}`, σ {data['noise_px']} px",
                label,
                cell(row["within_1m_5deg_pct"], 1),
                cell(row["heading_reported_pct"], 1),
                cell(row["wrong_end_pct"], 1),
            )
        )
    return rows


def vehicle_front_sweep_table() -> str:
    """``benchmarks/vehicle_heading.py``'s ``named_evidence_sweep`` on each validation run: the
    tracked vehicles within 1 m and 5° and with the wrong end in front, per value of the front
    rule's ``named_evidence``."""
    rows = []
    for name in VEHICLE_FRONT_RESULTS:
        data = benchmark(name)
        rows += _sweep_rows(data, "named_evidence_sweep", data["front_config"]["named_evidence"])
    header = ("scenario", "named_evidence", "% within 1 m and 5°", "% with a heading", "% wrong end")
    return markdown(header, rows)


VEHICLE_SIZE_RESULTS = (
    "vehicle_size_parked_low_quarter.json",
    "vehicle_size_parked_high_quarter.json",
    "vehicle_heading_parked_low.json",
    "vehicle_heading_parked_high.json",
)


def vehicle_size_gate_table() -> str:
    """``benchmarks/vehicle_heading.py``'s ``min_px_per_m_sweep`` on the parked validation
    scenarios rendered at a quarter and at half size: the tracked vehicles per value of the size
    gate ``min_px_per_m``."""
    rows = []
    for name in VEHICLE_SIZE_RESULTS:
        data = benchmark(name)
        label = data.get("image_size", data["data"])
        for row in _sweep_rows(data, "min_px_per_m_sweep", data["front_config"]["min_px_per_m"]):
            rows.append((f"{row[0]}, {label}", *row[1:]))
    header = ("scenario", "min_px_per_m", "% within 1 m and 5°", "% with a heading", "% wrong end")
    return markdown(header, rows)


VEHICLES_LABELLED_LONG = (
    "hrnet_vehicles_labelled_long_moving.json",
    "hrnet_vehicles_labelled_long_parked.json",
)


def vehicles_labelled_long_table() -> str:
    """``benchmarks/hrnet_vehicles.py --labelled-only`` on the moving and the parked validation
    clips: per clip the vehicle steps within 1 m and 5°, the first stage that lost the others
    (placement: no fused pose within 1 m; fit: no fused axis within 5°; tracker: the track), and
    the tracked steps with no heading and with one more than 90° off (the wrong end in front)."""
    rows, total = [], {"vehicle_steps": 0, "in_spec": 0, "placement": 0, "fit": 0, "tracker": 0}
    total |= {"unknown": 0, "wrong": 0}
    for name in VEHICLES_LABELLED_LONG:
        data = benchmark(name)
        for clip, result in data["datasets"].items():
            labelled = result["pipeline"]["labelled"]
            lost = labelled["first_lost_stage"]
            steps = labelled["vehicle_steps"]
            unknown = labelled["tracked_heading_unknown_steps"]
            wrong = labelled["tracked_wrong_end_steps"]
            for key, value in (
                ("vehicle_steps", steps),
                *((k, lost[k]) for k in ("in_spec", "placement", "fit", "tracker")),
                ("unknown", unknown),
                ("wrong", wrong),
            ):
                total[key] += value
            share = 100.0 * lost["in_spec"] / max(steps, 1)
            rows.append(
                (
                    f"`{clip}`",
                    str(data["steps"]),
                    str(steps),
                    f"{lost['in_spec']} ({share:.1f} %)",
                    f"{lost['placement']} / {lost['fit']} / {lost['tracker']}",
                    f"{unknown} / {wrong}",
                )
            )
    share = 100.0 * total["in_spec"] / max(total["vehicle_steps"], 1)
    rows.append(
        (
            "all",
            "",
            str(total["vehicle_steps"]),
            f"{total['in_spec']} ({share:.1f} %)",
            f"{total['placement']} / {total['fit']} / {total['tracker']}",
            f"{total['unknown']} / {total['wrong']}",
        )
    )
    header = (
        "clip",
        "steps",
        "vehicle steps",
        "within 1 m and 5°",
        "lost: no fused pose within 1 m / no fused axis within 5° / the track",
        "tracked with no heading / the wrong end (> 90° off)",
    )
    return markdown(header, rows)


CREW_LOAD_VEHICLE_RESULTS = ("crew_load_vehicles.json", "crew_load_vehicles_budget.json")


def crew_load_vehicles_table() -> str:
    """``benchmarks/crew_load.py`` with and without a budget on the vehicles' outline fits: per
    crew count, the time a step and the vehicle fits' share of it."""
    rows = []
    for name in CREW_LOAD_VEHICLE_RESULTS:
        data = benchmark(name)
        budget = data["vehicle_outline"]
        bound = (
            "none"
            if budget["max_fits_per_step"] is None and budget["budget_s"] is None
            else ", ".join(
                f"{key} {value}"
                for key, value in budget.items()
                if key != "min_px_per_m" and value is not None
            )
        )
        for row in data["rows"]:
            rows.append(
                (
                    bound,
                    str(row["people"]),
                    f"{1000 * row['step_s_median']:.0f}",
                    f"{1000 * row['stages_s_median']['vehicle_outline']:.0f}",
                    f"{row['vehicle_fits_per_step_median']:.0f}",
                    f"{row['vehicles_unrefined_per_step_median']:.0f}",
                )
            )
        growth = data["growth"]["cpu_s_per_step"]["crew_part"]
        rows.append((bound, "growth", "", "", "", f"crew part slope {cell(growth, 2)}"))
    header = ("vehicle budget", "people", "step ms", "vehicle fits ms", "vehicle fits", "vehicles unrefined")
    return markdown(header, rows) + f"\n\n{data['scale']}× size, {data['frames']} frames a cut, 7 cameras."


def people_tiles_table() -> str:
    """``benchmarks/people_tiles.py``: the shipped detector's person recall per layout of the
    frame (full frame, plus tiles), at the pipelines' score threshold and a diagnostic one."""
    data = benchmark("people_tiles.json")
    recall = data["recall"]
    rows = [
        (
            layout["layout"],
            f"{layout['people_scale_vs_full_frame']:.2f}×",
            str(layout["truth_boxes"]),
            cell(layout["recall_pct"], 1),
            cell(layout["recall_at_diagnostic_score_pct"], 1),
            f"{layout['matched_person_score_median']:.3f} / {layout['matched_person_score_max']:.3f}",
            f"{layout['unmatched_person_boxes_per_camera_frame_at_diagnostic_score']:.1f}",
            f"{layout['detector_seconds_per_camera_frame']:.2f}",
        )
        for layout in recall["layouts"]
    ]
    header = (
        "layout",
        "people's size",
        "true boxes",
        f"% recall at {data['score_threshold']:g}",
        f"% recall at {data['diagnostic_score']:g}",
        "matched score median / max",
        f"false boxes a camera frame at {data['diagnostic_score']:g}",
        "detector s a camera frame",
    )
    caption = (
        f"`{Path(recall['scenario']).name}`, {recall['time_steps']} time steps × {len(recall['cameras'])} cameras "
        f"at {resolution(recall['resolution'])}; a match: {data['match']}."
    )
    return markdown(header, rows) + "\n\n" + caption


def person_rule_label(rule: dict) -> str:
    """A person rule of the people benchmarks' JSON in a few words: birth confidence × hits of the
    window, and for a rule by birth evidence the hits that favour a person, or ``evidence_hits``
    hits and the nats of the window."""
    label = f"{rule['birth_confidence']:g} × {rule['confirm_hits']} of {rule['confirm_window']}"
    if rule.get("confirm_evidence") is None:
        return label
    return f"{label} favouring, or {rule['evidence_hits']} and {rule['confirm_evidence']:g} nats"


def people_step_blame_table() -> str:
    """``benchmarks/people_step_blame.py``: per validation dataset and person rule, the person-steps
    within 1 m and the cause of each one that is not, with the ghosts and ID switches."""
    data = benchmark("people_step_blame.json")
    causes = list(data["in_use"]["datasets"][0]["causes"])
    header = [
        "dataset",
        "person rule",
        "% within 1 m",
        "median m",
        *causes[1:],
        "ghosts a step",
        "ID switches",
    ]
    rows = []
    rules = [(data, "other_person_boxes_rule", "other person boxes"), (data, "in_use", "people detector")]
    hits_alone = {
        **data["in_use"],
        "confirm_evidence": None,
        "evidence_hits": None,
    }
    keys = ("birth_confidence", "confirm_hits", "confirm_window", "confirm_evidence")
    for rule in data["grid"]:
        if data["in_use"].get("confirm_evidence") is not None and all(
            rule.get(k) == hits_alone.get(k) for k in keys
        ):
            rules.append(({"grid_rule": rule}, "grid_rule", "people detector, hits alone"))
    if (RESULTS / "people_step_blame_no_height_gate.json").is_file():
        ungated = benchmark("people_step_blame_no_height_gate.json")
        rules.append((ungated, "in_use", "people detector, no height check"))
    for index, dataset in enumerate(data["datasets"]):
        for source, key, label in rules:
            rule = source[key]
            row = rule["datasets"][index]
            rows.append(
                (
                    f"`{Path(dataset['scenario']).name}`",
                    f"{label}: {person_rule_label(rule)}",
                    cell(row["within_1m_pct"], 1),
                    cell(row["distance_median_m"], 3),
                    *(str(row["causes"][c]) for c in causes[1:]),
                    f"{row['ghosts_per_step']:.2f}",
                    str(row["id_switches"]),
                )
            )
    first = data["datasets"][0]
    caption = (
        f"{data['pipeline']}; {', '.join(first['cameras'])} at {resolution(first['resolution'])}; "
        "person rule: birth confidence × hits to confirm of the first steps (by birth evidence: the "
        "hits that favour a person, or two hits and the nats of those steps); causes in person-steps; "
        "person boxes through the height check (`geometry/person_height.py`) but in the rows that say none."
    )
    return markdown(header, rows) + "\n\n" + caption


def people_ghosts_table() -> str:
    """``benchmarks/people_ghosts.py``: ghost people a step per person rule over the validation
    suite's renders, and the scenes each rule makes ghosts on."""
    data = benchmark("people_ghosts.json")
    header = ["person rule", "ghosts a step", "scenes with a ghost", "time steps"]
    rows = []
    for index, rule in enumerate(data["overall"]):
        scenes = sum(1 for row in data["datasets"] if row["rules"][index]["ghosts"] > 0)
        rows.append(
            (
                person_rule_label(rule),
                f"{rule['ghosts_per_step']:.3f}",
                f"{scenes} of {len(data['datasets'])}",
                str(rule["time_steps"]),
            )
        )
    caption = (
        f"people detector at {data['people_score_threshold']:g}, ground stage"
        f"{' with the person height check' if data.get('person_height_gate') else ''}, the run's tracker; "
        "the first two rows: the rule for other person boxes, the rule in use."
    )
    return markdown(header, rows) + "\n\n" + caption


def people_box_height_table() -> str:
    """``benchmarks/people_box_height.py``: the people detector's box-height error against the
    truth boxes per truth-height bin and image size, and the share of true and false person boxes
    the person height check passes at each tolerance."""
    data = benchmark("people_box_height.json")
    header = [
        "image",
        "truth box px",
        "boxes",
        "detected − truth px: median / σ",
        "truth − model px: median / σ",
        "detected − model px: median / σ",
    ]
    rows = []
    for size, found in data["by_image_size"].items():
        for row in found["bins"]:
            low, high = row["truth_height_px"]
            rows.append(
                (
                    resolution(size),
                    f"{low:g}–{high:g}" if high is not None else f"{low:g}+",
                    str(row["gate"]["count"]),
                    *(
                        pair(row[k]["median_px"], row[k]["sigma_px"], 1)
                        for k in ("detector", "model", "gate")
                    ),
                )
            )
    shipped = data["shipped_gate"]
    check = [
        "image",
        "fitted σ: floor px / share",
        "tolerance σ",
        "% true boxes passed",
        "false boxes passed",
    ]
    checks = []
    for size, found in data["by_image_size"].items():
        fitted = found["fitted"]
        false_count = len(found["false_boxes"])
        for row in found["shipped_gate_pass"]:
            passed = row["false_boxes_passed_pct"]
            checks.append(
                (
                    resolution(size),
                    f"{fitted['box_sigma_px']:.2f} / {100 * fitted['box_sigma_fraction']:.1f} %",
                    f"{row['tolerance_sigma']:g}",
                    cell(row["true_boxes_passed_pct"], 1),
                    "—" if passed is None else f"{round(passed * false_count / 100)} of {false_count}",
                )
            )
    names = ", ".join(f"`{d['dataset']}`" for d in data["datasets"])
    caption = (
        f"{names}; people detector at {data['people_score_threshold']:g}; whole truth boxes matched one-to-one at IoU "
        f">= {data['iou']:g}; σ: 1.4826 × MAD; model: an upright {shipped['height_m']:g} m body facing the camera "
        f"at the foot ray's range. The passes: within the tolerance of the expected range (the body facing the "
        f"camera to side-on) at the shipped check's σ (floor {shipped['box_sigma_px']:g} px, "
        f"{100 * shipped['box_sigma_fraction']:g} % of the height, the body heights' spread)."
    )
    return markdown(header, rows) + "\n\n" + markdown(check, checks) + "\n\n" + caption


def people_detector_table() -> str:
    """``benchmarks/people_detector.py``: the people detector's person recall per distance and box
    height beside the Faster R-CNN's full-frame pass, and the hrnet pipeline's people rows with
    each."""
    data = benchmark("people_detector.json")
    recall = data["recall"]
    header = ["detector", "score", "true boxes", "% recall"]
    bins = recall["detectors"][0]
    header += [f"% recall {b['distance_m']} m" for b in bins["recall_by_distance"]]
    header += [f"% recall {b['box_height_px']} px tall" for b in bins["recall_by_box_height"]]
    header += ["false boxes a camera frame", "s a camera frame"]
    rows = []
    for found in recall["detectors"]:
        seconds = found.get("seconds_per_camera_frame", found.get("detector_seconds_per_camera_frame"))
        score = found.get("score_threshold", data.get("faster_rcnn_score_threshold"))
        rows.append(
            (
                found["detector"],
                cell(score, 2),
                str(found["truth_boxes"]),
                cell(found["recall_pct"], 1),
                *(cell(b["recall_pct"], 1) for b in found["recall_by_distance"]),
                *(cell(b["recall_pct"], 1) for b in found["recall_by_box_height"]),
                f"{found['unmatched_person_boxes_per_camera_frame']:.2f}",
                f"{seconds:.2f}",
            )
        )
    caption = (
        f"`{Path(recall['scenario']).name}`, {recall['time_steps']} time steps × {len(recall['cameras'])} cameras "
        f"at {resolution(recall['resolution'])}; a match: {data['match']}."
    )
    text = markdown(header, rows) + "\n\n" + caption
    people = data.get("people_rows")
    if people:
        row_header = (
            "person boxes from",
            "% within 1 m",
            "median / p95 m",
            "ID switches",
            "false a time step",
            "s a time step",
        )
        lines = [
            (
                run["person_boxes_from"],
                cell(run["person"]["within_spec_pct"], 1),
                pair(run["person"]["distance_median_m"], run["person"]["distance_p95_m"], 3),
                str(run["person"]["id_switches"]),
                f"{run['person']['false_positives_per_frame']:.2f}",
                f"{run['pipeline_seconds_per_time_step']:.2f}",
            )
            for run in people["runs"]
        ]
        text += (
            "\n\n"
            + markdown(row_header, lines)
            + "\n\n"
            + (
                f"`{Path(people['scenario']).name}` (a validation scenario), {people['time_steps']} time steps × "
                f"{len(people['cameras'])} cameras at {resolution(people['resolution'])}, {people['pipeline']}; "
                f"{people['runs'][0]['person']['assets']} crew."
            )
        )
    return text


# --- the sim2real experiment --------------------------------------------------------------------


def sim2real_table(path: Path = DOC_RESULTS / "sim2real" / "metrics.json") -> str:
    """The sim2real experiment's primary network per regime: OKS AP on the "real" clip and the
    in-spec share of each pose row on both clips (``patriot experiment sim2real``'s metrics.json)."""
    metrics = load(path)
    network = metrics["primary_network"]

    def spec(poses: dict[str, Any], rows: Sequence[str]) -> str:
        return " / ".join(f"{cell(poses[row]['in_spec_pct'], 1)}" for row in rows) + " %"

    rows = []
    for regime, entry in metrics["regimes"].items():
        numbers = entry["networks"][network]
        rows.append(
            (
                regime,
                cell(numbers["real_test"]["oks_ap"], 3),
                cell(numbers["real_test"]["px_median"], 1),
                spec(numbers["real_test"]["poses"], ("keypoints", "outline_nominal", "outline_true")),
                cell(numbers["synthetic_test"]["oks_ap"], 3),
                spec(numbers["synthetic_test"]["poses"], ("keypoints", "outline_nominal")),
            )
        )
    header = (
        f"{network}: regime",
        "OKS AP, real clip",
        "median px, real clip",
        "in spec, real clip: keypoints / outline nominal / outline true mesh",
        "OKS AP, synthetic clip",
        "in spec, synthetic clip: keypoints / outline",
    )
    return markdown(header, rows)
