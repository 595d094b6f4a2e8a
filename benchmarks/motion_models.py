"""Aircraft motion models on a scenario suite: the constant-velocity filter against the kinematic
(unicycle) one, per scenario and pipeline.

    PYTHONPATH=src .venv/bin/python benchmarks/motion_models.py --suite validation \\
        --cache /tmp/kp/cache --out benchmarks/results/motion_models.json

Each model runs the whole suite through ``patriot eval``'s machinery
(:func:`patriot.evaluation.suite.evaluate_suite`) with the run's default tracker
(:func:`patriot.pipelines.runner.default_tracker`) given that model for its aircraft tracks;
``--set NAME=VALUE`` changes a :class:`patriot.tracking.FilterConfig` field for the kinematic model
(its noise settings). Per scenario, pipeline and model: % of aircraft steps in spec, heading and
distance p95, ID switches and false aircraft per step; and the suite's summary.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import asdict, fields, replace
from pathlib import Path
from typing import Any

from patriot.evaluation.experiment import variants
from patriot.evaluation.suite import evaluate_suite
from patriot.io import write_json
from patriot.outputs import prepare_output_dir
from patriot.pipelines import runner
from patriot.synth.suites import load_suite
from patriot.tracking import FilterConfig
from patriot.tracking.roles import CrewTracker

KEPT = ("in_spec_pct", "angle_p95_deg", "distance_p95_m")


DEFAULT_TRACKER = runner.default_tracker


def tracker_factory(motion: str, filter_config: FilterConfig):
    """The run's default tracker (:func:`runner.default_tracker`) with ``motion`` for aircraft."""

    def make(pipeline=None) -> CrewTracker:
        base = DEFAULT_TRACKER(pipeline)
        return CrewTracker(replace(base.config, aircraft_motion=motion, filter=filter_config))

    return make


def scores(metrics: dict[str, Any]) -> dict[str, Any]:
    """Per scenario and pipeline: the kept aircraft scores, ID switches, false aircraft per step."""
    out: dict[str, Any] = {}
    for name, scenario in metrics["scenarios"].items():
        out[name] = {}
        for label, result in scenario["pipelines"].items():
            row = {key: round(float(result["all"][key]), 3) for key in KEPT}
            row["id_switches"] = int(result["id_switches"])
            row["false_aircraft_per_step"] = round(float(result["false_aircraft_per_step"]), 3)
            out[name][label] = row
    summary = {}
    for label, result in metrics["summary"].items():
        summary[label] = {
            key: round(float(result[key]), 3)
            for key in ("in_spec_pct", "angle_p95_deg", "distance_p95_m", "false_aircraft_per_step")
        }
        summary[label]["id_switches"] = int(result["id_switches"])
    return {"scenarios": out, "summary": summary}


def parse_settings(items: list[str]) -> dict[str, float]:
    names = {item.name for item in fields(FilterConfig)}
    settings = {}
    for item in items:
        name, _, value = item.partition("=")
        if name not in names or not value:
            raise SystemExit(f"--set {item!r}: expected NAME=VALUE with NAME a FilterConfig field")
        settings[name] = float(value)
    return settings


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--suite", default="validation")
    parser.add_argument("--cache", type=Path, required=True)
    parser.add_argument("--pipelines", default="oracle")
    parser.add_argument("--oracle-noise", default="0.5,1")
    parser.add_argument("--models", default="constant_velocity,kinematic")
    parser.add_argument("--scenarios", default="", help="comma-separated scenario names (default: all)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    settings = parse_settings(args.set)
    suite = load_suite(args.suite)
    if args.scenarios:
        wanted = set(args.scenarios.split(","))
        suite = replace(suite, scenarios=tuple(s for s in suite.scenarios if s.scenario.name in wanted))
        if {s.scenario.name for s in suite.scenarios} != wanted:
            raise SystemExit(f"--scenarios: not all of {sorted(wanted)} are in suite {args.suite!r}")
    rows = variants(args.pipelines.split(","), ["deck"], [float(v) for v in args.oracle_noise.split(",")])
    results: dict[str, Any] = {
        "suite": args.suite,
        "pipelines": args.pipelines,
        "oracle_noise": args.oracle_noise,
        "kinematic_settings": settings,
        "kinematic_config": asdict(replace(FilterConfig(), **settings)),
        "models": {},
    }
    try:
        for motion in args.models.split(","):
            config = replace(FilterConfig(), **settings) if motion == "kinematic" else FilterConfig()
            runner.default_tracker = tracker_factory(motion, config)
            with tempfile.TemporaryDirectory() as tmp:
                target = prepare_output_dir(Path(tmp) / "report", "eval", inputs=[args.cache])
                metrics = evaluate_suite(suite, target, args.cache, rows, progress=False, log=lambda _: None)
            results["models"][motion] = scores(metrics)
            print(motion, results["models"][motion]["summary"], file=sys.stderr)
    finally:
        runner.default_tracker = DEFAULT_TRACKER
    if args.out is not None:
        write_json(args.out, results)


if __name__ == "__main__":
    main()
