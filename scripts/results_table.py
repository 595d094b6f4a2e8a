"""Write the generated tables of README.md and docs/results.md from committed results.

Each generated block of those files lies between ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->``
and is made by the :class:`GeneratedBlock` of that NAME (README_BLOCKS, RESULTS_DOC_BLOCKS) from
committed JSON only: the benchmarks' files under ``benchmarks/results/`` (each written by the
benchmark its table names) and the evaluation reports' ``metrics.json`` under ``docs/results/``
(written by ``patriot eval``; the suite tables from ``docs/results/evaluation/``). None is typed
by hand, and a marker with no generator, or a generator whose markers are missing, is an error.
Rerun this after a benchmark or an evaluation rewrites its file:

    .venv/bin/python scripts/results_table.py            # rewrite the tables
    .venv/bin/python scripts/results_table.py --check    # exit 1 when a table is out of date

The tables of docs/results.md are made in scripts/doc_tables.py.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import doc_tables  # scripts/doc_tables.py, beside this file

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
RESULTS = ROOT / "benchmarks" / "results"
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"
RESULTS_DOC = ROOT / "docs" / "results.md"
SUITE_METRICS = ROOT / "docs" / "results" / "evaluation" / "metrics.json"
SUITE_BEGIN, SUITE_END = "<!-- suite:begin -->", "<!-- suite:end -->"
LIVE_BEGIN, LIVE_END = "<!-- live:begin -->", "<!-- live:end -->"

HEADER = (
    "| measured | in spec (1 m, 0.5°) | median / p95 position error (m) | median / p95 yaw error (°) "
    "| time | made by |",
    "|---|---|---|---|---|---|",
)


def _load(name: str) -> Any:
    return json.loads((RESULTS / name).read_text(encoding="utf-8"))


def _pct(value: float) -> str:
    return f"{value:.1f} %"


def _pair(median: float, p95: float, digits: int) -> str:
    return f"{median:.{digits}f} / {p95:.{digits}f}"


def _ms(seconds: float) -> str:
    return f"{seconds * 1000:.0f}"


def solver_rows() -> list[str]:
    """Random F/A-18 poses over the deck, keypoints with Gaussian pixel noise, the island rig."""
    data = _load("solvers.json")
    command = f"`benchmarks/solvers.py --cases {data['cases']} --seed {data['seed']}`"
    names = {
        "deck": "`deck` solver, every camera",
        "pnp-svd": "`pnp-svd` (the paper's), one camera",
    }
    rows = []
    for noise_key, noise in (("0.5px", "0.5"), ("1.0px", "1")):
        for solver, label in names.items():
            row = data["noise"][noise_key][solver]
            rows.append(
                f"| {label}, keypoints ± {noise} px ({data['cases']} random poses) "
                f"| {_pct(row['in_spec_pct'])} "
                f"| {_pair(row['distance_m']['median'], row['distance_m']['p95'], 3)} "
                f"| {_pair(row['yaw_deg']['median'], row['yaw_deg']['p95'], 3)} "
                f"| {row['time_ms_median']:.1f} ms a solve | {command} |"
            )
    return rows


def solver_batch_rows() -> list[str]:
    """The batched deck solve against scipy's per-problem one, at the most aircraft measured."""
    data = _load("solver_batch.json")
    most = max(data["aircraft"], key=int)
    row = data["aircraft"][most]
    diff = f"{row['largest_difference']['position_m']:.0e}".replace("e-0", "e-")
    return [
        f"| batched `deck` solve vs one scipy solve per aircraft, {most} aircraft in view "
        f"| | the same poses to {diff} m | "
        f"| {row['batched_ms']:.0f} vs {row['scipy_ms']:.0f} ms a time step ({row['speedup']:.2f}×) "
        f"| `benchmarks/solver_batch.py --scenes {data['scenes']} --repeats {data['repeats']}` |"
    ]


def outline_rows() -> list[str]:
    """Poses of the built-in scenario pushed off the truth, then refined on the outline."""
    data = _load("outline.json")
    pushed, refined = data["pushed"], data["refined"]
    push = data["push"]
    return [
        f"| outline refinement of true poses pushed {push['m']:g} m / {push['deg']:g}° off "
        f"({data['time_steps']} time steps of the built-in scenario) "
        f"| {_pct(pushed['in_spec_pct'])} → {_pct(refined['in_spec_pct'])} "
        f"| {_pair(pushed['median_m'], pushed['p95_m'], 3)} → {_pair(refined['median_m'], refined['p95_m'], 3)} "
        f"| {_pair(pushed['median_deg'], pushed['p95_deg'], 2)} → "
        f"{_pair(refined['median_deg'], refined['p95_deg'], 2)} "
        f"| {data['ms_per_aircraft']:.0f} ms an aircraft "
        f"| `benchmarks/outline.py --frames {data['time_steps']}` |"
    ]


def topdown_rows() -> list[str]:
    """The top-down pipelines' stage times per camera frame, shipped weights."""
    data = _load("topdown.json")
    command = f"`benchmarks/topdown.py --frames {data['time_steps']} --threads {data['threads']}`"
    rows = []
    for name, stages in (("hrnet", ("detector", "keypoints", "solver+fusion", "outline")),
                         ("encdec", ("detector", "yaw", "outline"))):  # fmt: skip
        times = data[name]["batched_cameras"]
        split = ", ".join(f"{stage.replace('+', ' + ')} {_ms(times[stage])}" for stage in stages)
        rows.append(
            f"| `{name}` pipeline, one camera frame of the built-in scenario "
            f"({data['threads']} CPU threads) | | | "
            f"| {_ms(times['total'])} ms ({split}) | {command} |"
        )
    return rows


def bottomup_rows() -> list[str]:
    """The shipped pifpaf network and its tracked pipeline's growth with the aircraft in view."""
    data = _load("bottomup.json")[0]
    few, many = data["aircraft_in_view_2"], data["aircraft_in_view_40"]
    return [
        f"| `pifpaf` pipeline, one camera frame ({data['input'].replace('x', '×')}, {data['threads']} CPU thread) | | | "
        f"| {data['pifpaf_pipeline_2_s']:.2f} s with {few} aircraft in view, "
        f"{data['pifpaf_pipeline_40_s']:.2f} s with {many} ({data['pifpaf_pipeline_growth']:.2f}×) "
        f"| `benchmarks/bottomup.py --pifpaf shipped --threads {data['threads']}` |"
    ]


def render_rows() -> list[str]:
    """The renderer on a deck of 20 aircraft."""
    data = _load("render.json")
    scene = data["scene"]
    rates = ", ".join(
        f"{res['render_images_per_s']:.1f} images/s at {name.replace('x', '×')}"
        for name, res in data["resolutions"].items()
    )
    return [
        f"| renderer, {scene['aircraft']} aircraft, {scene['people']} people, "
        f"{scene['tractors']} tractors (Mesa llvmpipe) | | | | {rates} | `benchmarks/render.py --repeats 3` |"
    ]


def runtime_rows() -> list[str]:
    """The hrnet pipeline on torch and on ONNX Runtime, measured in one run."""
    data = _load("runtime_540p.json")
    torch_ms, onnx_ms = data["torch"]["total"], data["onnx"]["total"]
    return [
        f"| `hrnet` on torch vs ONNX Runtime, one camera frame at "
        f"{data['image_size'][0]}×{data['image_size'][1]} "
        f"({data['threads']} CPU threads) | | | | {torch_ms:.0f} vs {onnx_ms:.0f} ms "
        f"({data['torch_over_onnx']['total']:.2f}×) | `benchmarks/runtime.py --frames {data['time_steps']}` |"
    ]


def live_settings_rows() -> list[str]:
    """The hrnet pipeline with `patriot live`'s settings beside torch, measured in one run."""
    data = _load("runtime.json")
    torch_ms, live_ms = data["torch"]["total"], data["onnx_live"]["total"]
    return [
        f"| `hrnet` with `patriot live`'s settings (ONNX Runtime, the detector on 2 cameras a step "
        f"in turn, the rest cropped at the tracks) vs torch, one camera frame at "
        f"{data['image_size'][0]}×{data['image_size'][1]} ({data['threads']} CPU threads) "
        f"| {data['in_spec_pct']['onnx_live']:.1f} % vs {data['in_spec_pct']['torch']:.1f} % (single steps) "
        f"| | | {live_ms:.0f} vs {torch_ms:.0f} ms ({torch_ms / live_ms:.2f}×) "
        f"| `benchmarks/runtime.py --frames {data['time_steps']} --sweep-repeats 0` |"
    ]


def live_rows() -> list[str]:
    """`patriot live` on the built-in scenario played as 7 live streams into a real board."""
    rows = []
    for name in ("live.json", "live_1080p.json"):
        data = _load(name)
        spec = data["in_spec_pct"]
        glass = data["glass_to_board_s"]
        rows.append(
            f"| `patriot live` `{data['pipeline']}` ({data['runtime']}), 7 streams at "
            f"{data['resolution'].replace('x', '×')}, 5 fps, into the board "
            f"| {_pct(spec['live_processed_steps'])} live vs {_pct(spec['offline_same_frames'])} offline "
            f"on the same frames | | | {data['processed_hz']:.2f} steps/s, glass to board "
            f"{glass['p50']:.1f} s (p95 {glass['p95']:.1f}) | `benchmarks/live.py --pipeline {data['pipeline']}` |"
        )
    return rows


LIVE_TARGETS = {
    "glass_to_board_p95": "p95 glass to board",
    "processed_hz": "processed rate",
    "in_spec_gap": "in spec within 2 points",
}


def live_table() -> str:
    """docs/results.md's table of the live runs on the built-in scenario, from their JSON files."""
    lines = [
        "| clip | pipeline | processed rate | glass to board p50 / p95 | in spec live / offline (same frames) "
        "| load average | targets missed |",
        "|---|---|---:|---:|---:|---:|---|",
    ]
    for name in ("live.json", "live_1080p.json", "live_pifpaf_shufflenet.json"):
        data = _load(name)
        spec, glass = data["in_spec_pct"], data["glass_to_board_s"]
        weights = data.get("checkpoint")
        pipeline = f"`{data['pipeline']}`" + (f" on `{weights}`" if weights else "")
        lines.append(
            f"| {data['resolution'].replace('x', '×')} (`benchmarks/results/{name}`) | {pipeline} "
            f"| {data['processed_hz']:.2f} steps/s | {glass['p50']:.2f} / {glass['p95']:.2f} s "
            f"| {_pct(spec['live_processed_steps'])} / {_pct(spec['offline_same_frames'])} "
            f"| {data['machine']['load_average_1min_before']:.1f} "
            f"| {', '.join(LIVE_TARGETS[k] for k, met in data['meets'].items() if not met) or 'none'} |"
        )
    return "\n".join(lines)


SECTIONS: tuple[Callable[[], list[str]], ...] = (
    solver_rows,
    solver_batch_rows,
    outline_rows,
    topdown_rows,
    bottomup_rows,
    render_rows,
    runtime_rows,
    live_settings_rows,
    live_rows,
)


def table() -> str:
    """The results table as Markdown, one line per row."""
    lines = list(HEADER)
    for section in SECTIONS:
        lines.extend(section())
    return "\n".join(lines)


def _cell(value: float | None, digits: int) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def suite_tables(metrics: dict[str, Any]) -> str:
    """The suite run's summary (one row per pipeline, every aircraft step pooled), then the
    in-spec share per scenario and per aircraft type and wing state, as Markdown."""
    summary, labels = metrics["summary"], list(metrics["pipelines"])
    lines = [
        "| pipeline | time steps | aircraft steps | in spec (1 m, 0.5°) | median / p95 position error (m) "
        "| median / p95 yaw error (°) | false aircraft a step | ID switches | type right |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label in labels:
        row = summary[label]
        confusion = row["type_confusion"]
        right = 100.0 * confusion["correct"] / confusion["matched"] if confusion["matched"] else None
        lines.append(
            f"| `{label}` | {row['steps']} | {row['aircraft_steps']} | {_cell(row['in_spec_pct'], 1)} % "
            f"| {_cell(row['distance_median_m'], 3)} / {_cell(row['distance_p95_m'], 3)} "
            f"| {_cell(row['angle_median_deg'], 2)} / {_cell(row['angle_p95_deg'], 2)} "
            f"| {_cell(row['false_aircraft_per_step'], 2)} | {row['id_switches']} | {_cell(right, 1)} % |"
        )
    header = " | ".join(f"`{label}`" for label in labels)
    lines += [
        "",
        f"| scenario (% of aircraft steps in spec) | covers | {header} |",
        "|---|---|" + "---|" * len(labels),
    ]
    for name, scenario in metrics["scenarios"].items():
        cells = " | ".join(_cell(summary[label]["by_scenario"].get(name), 1) for label in labels)
        lines.append(f"| `{name}` | {', '.join(scenario['covers'])} | {cells} |")
    kinds = sorted({kind for label in labels for kind in summary[label]["by_kind"]})
    lines += [
        "",
        f"| aircraft (% of steps in spec) | aircraft steps | {header} |",
        "|---|---|" + "---|" * len(labels),
    ]
    for kind in kinds:
        by_kind = [summary[label]["by_kind"].get(kind, {}) for label in labels]
        steps = max(k.get("aircraft_steps", 0) for k in by_kind)
        cells = " | ".join(_cell(k.get("in_spec_pct"), 1) for k in by_kind)
        lines.append(f"| {kind} | {steps} | {cells} |")
    return "\n".join(lines)


@dataclass(frozen=True)
class GeneratedBlock:
    """One generated part of a Markdown file: the text between ``<!-- NAME:begin -->`` and
    ``<!-- NAME:end -->``, made by ``make`` from committed JSON."""

    name: str
    make: Callable[[], str]

    @property
    def markers(self) -> tuple[str, str]:
        return f"<!-- {self.name}:begin -->", f"<!-- {self.name}:end -->"


MARKER = re.compile(r"<!-- ([a-z0-9-]+):begin -->")
BUILTIN = ("builtin/oracle/metrics.json",)
TOPDOWN = ("builtin/hrnet*/metrics.json", "builtin/encdec*/metrics.json")
POORER = ("builtin-degraded/*/metrics.json", "builtin-harsh/*/metrics.json")
CREW = (
    "crew-noon/oracle*/metrics.json",
    "crew-dusk/oracle*/metrics.json",
    "crew-noon/hrnet*/metrics.json",
    "crew-dusk/hrnet*/metrics.json",
)
BOTTOMUP = ("builtin/pifpaf*/metrics.json", "builtin/higherhrnet*/metrics.json")

README_BLOCKS = (GeneratedBlock("results", table),)
RESULTS_DOC_BLOCKS = (
    GeneratedBlock("suite", lambda: suite_tables(json.loads(SUITE_METRICS.read_text(encoding="utf-8")))),
    GeneratedBlock("oracle", lambda: doc_tables.eval_table(BUILTIN)),
    GeneratedBlock("paper", lambda: doc_tables.paper_table(BUILTIN)),
    GeneratedBlock("topdown", lambda: doc_tables.eval_table(TOPDOWN)),
    GeneratedBlock("topdown-frame", doc_tables.topdown_frame_table),
    GeneratedBlock("outline", doc_tables.outline_table),
    GeneratedBlock(
        "poorer-effects",
        lambda: doc_tables.effects_table(("two-aircraft-degraded.json", "two-aircraft-harsh.json")),
    ),
    GeneratedBlock("poorer", lambda: doc_tables.eval_table(POORER)),
    GeneratedBlock("bottomup", lambda: doc_tables.eval_table(BOTTOMUP)),
    GeneratedBlock("bottomup-frame", doc_tables.bottomup_frame_table),
    GeneratedBlock("pifpaf-backbones", doc_tables.pifpaf_backbones_table),
    GeneratedBlock("solvers", doc_tables.solvers_table),
    GeneratedBlock("solver-batch", doc_tables.solver_batch_table),
    GeneratedBlock("render", doc_tables.render_table),
    GeneratedBlock("live-validation", doc_tables.live_validation_table),
    GeneratedBlock("live", live_table),
    GeneratedBlock("live-runtime", doc_tables.runtime_table),
    GeneratedBlock("live-profile", doc_tables.live_profile_table),
    GeneratedBlock("people", lambda: doc_tables.ground_table(CREW)),
    GeneratedBlock("people-tiles", doc_tables.people_tiles_table),
    GeneratedBlock("people-detector", doc_tables.people_detector_table),
    GeneratedBlock("people-step-blame", doc_tables.people_step_blame_table),
    GeneratedBlock("people-ghosts", doc_tables.people_ghosts_table),
    GeneratedBlock("people-box-height", doc_tables.people_box_height_table),
    GeneratedBlock("jerseys", doc_tables.jersey_table),
    GeneratedBlock("vehicle-heading", doc_tables.vehicle_heading_table),
    GeneratedBlock(
        "vehicle-heading-dusk", lambda: doc_tables.vehicle_heading_table("vehicle_heading_dusk.json")
    ),
    GeneratedBlock("vehicle-front-sweep", doc_tables.vehicle_front_sweep_table),
    GeneratedBlock("vehicle-size-gate", doc_tables.vehicle_size_gate_table),
    GeneratedBlock("crew-load-vehicles", doc_tables.crew_load_vehicles_table),
    GeneratedBlock("vehicles-labelled-long", doc_tables.vehicles_labelled_long_table),
    GeneratedBlock("sim2real", doc_tables.sim2real_table),
)


def replace_between(text: str, begin: str, end: str, body: str, where: Path) -> str:
    """``text`` with the part between the ``begin`` and ``end`` markers replaced by ``body``."""
    start, stop = text.find(begin), text.find(end)
    if start < 0 or stop < start or text.find(begin, start + 1) >= 0:
        raise SystemExit(f"{where}: needs one {begin} ... {end} pair")
    return text[: start + len(begin)] + "\n" + body + "\n" + text[stop:]


def rewrite_blocks(text: str, blocks: Sequence[GeneratedBlock], where: Path) -> str:
    """``text`` with every block of ``blocks`` made afresh. A marker in ``text`` that no block
    makes, or a block whose markers ``text`` lacks, is an error: no table is left typed."""
    known = {block.name for block in blocks}
    unknown = sorted(set(MARKER.findall(text)) - known)
    if unknown:
        raise SystemExit(f"{where}: no generator for the blocks {', '.join(unknown)}")
    for block in blocks:
        text = replace_between(text, *block.markers, block.make(), where)
    return text


def rewrite(text: str) -> str:
    """README.md's ``text`` with the part between the results markers replaced by the current table."""
    return rewrite_blocks(text, README_BLOCKS, README)


def rewrite_results_doc(text: str, metrics_path: Path = SUITE_METRICS) -> str:
    """docs/results.md's ``text`` with the suite tables made from ``metrics_path``."""
    metrics = json.loads(metrics_path.read_text(encoding="utf-8"))
    return replace_between(text, SUITE_BEGIN, SUITE_END, suite_tables(metrics), RESULTS_DOC)


def rewrite_live_table(text: str) -> str:
    """docs/results.md's ``text`` with the live table made from the live benchmarks' files."""
    return replace_between(text, LIVE_BEGIN, LIVE_END, live_table(), RESULTS_DOC)


def rewrite_doc(text: str) -> str:
    """docs/results.md's ``text`` with every generated block made afresh."""
    return rewrite_blocks(text, RESULTS_DOC_BLOCKS, RESULTS_DOC)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--check", action="store_true", help="exit 1 if a table is out of date")
    parser.add_argument("--readme", type=Path, default=README, help="the file to rewrite (default README.md)")
    parser.add_argument(
        "--results-doc",
        type=Path,
        default=RESULTS_DOC,
        help="the results document to rewrite (default docs/results.md)",
    )
    args = parser.parse_args(argv)
    stale = []
    for path, update in ((args.readme, rewrite), (args.results_doc, rewrite_doc)):
        text = path.read_text(encoding="utf-8")
        updated = update(text)
        if updated == text:
            continue
        if args.check:
            stale.append(path)
        else:
            path.write_text(updated, encoding="utf-8")
    for path in stale:
        print(f"{path}: a generated table is out of date; run scripts/results_table.py", file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
