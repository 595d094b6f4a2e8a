"""The outline refinement's thresholds on a scenario suite: each :class:`OutlineConfig` field
moved one at a time around its default, an image pipeline (``hrnet`` unless ``--pipeline``; deck solver,
outline on) run over the whole suite for each candidate value.

    PYTHONPATH=src .venv/bin/python benchmarks/outline_thresholds.py --suite validation \\
        --cache /tmp/kp/cache --threads 1 \\
        --set min_supported_inliers=210,525 --set min_inliers_to_overrule=150,375 \\
        --set prior_agreement_m=0.3,0.75 --set prior_agreement_deg=0.6,1.5 \\
        --set max_median_residual_px=0.5,0.75 --set min_inlier_fraction=0.3,0.5 \\
        --out benchmarks/results/outline_thresholds_validation.json

The defaults run once (the baseline), then every ``--set NAME=V1,V2,...`` value with all other
fields at their defaults. Each run goes through ``patriot eval``'s machinery
(:func:`patriot.evaluation.suite.evaluate_suite`) with an
:class:`patriot.evaluation.experiment.Variant` carrying the candidate :class:`OutlineConfig`.
Per candidate: the suite's summary (% of aircraft steps in spec, heading and distance p95, false
aircraft per step, ID switches) and each scenario's % in spec.

The thresholds are chosen here, on the validation suite; the evaluation suite, where results are
reported, is refused unless ``--final-report`` says the run reports the chosen settings (no
candidates are then allowed). A candidate replaces a default only where it raises the suite's
in-spec share without more false aircraft or ID switches.

The settings serve every image pipeline; ``--pipeline`` (default ``hrnet``) says which one a run
measures. A pipeline whose poses start closer than others' (HRNet's keypoint solve, about a degree
off) seldom meets the starts far off that the looser gates would let a wrong fit through from
(the encdec network's, tens of degrees), so a candidate that helps it must also keep
``tests/pipelines/test_outline_rendered.py``'s far-start searches right.

The refiner searches on one thread here (``workers=1``): the poses do not depend on the number
(:class:`OutlineConfig`), and one thread keeps a run off cores other jobs use.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import asdict, fields, replace
from pathlib import Path
from typing import Any

import cv2

from patriot.commands.threads import apply_threads, positive_int
from patriot.evaluation.experiment import Variant
from patriot.evaluation.suite import evaluate_suite
from patriot.io import write_json
from patriot.outputs import prepare_output_dir
from patriot.pipelines.outline_config import OutlineConfig
from patriot.pipelines.registry import BUILDERS
from patriot.synth.suites import load_suite

SUMMARY_KEYS = ("in_spec_pct", "angle_p95_deg", "distance_p95_m", "false_aircraft_per_step")
EVALUATION_SUITE = "evaluation"


def scores(metrics: dict[str, Any], label: str) -> dict[str, Any]:
    """The suite summary of ``label`` (rounded) and each scenario's % of aircraft steps in spec."""
    result = metrics["summary"][label]
    summary: dict[str, Any] = {key: round(float(result[key]), 3) for key in SUMMARY_KEYS}
    summary["id_switches"] = int(result["id_switches"])
    per_scenario = {
        name: round(float(scenario["pipelines"][label]["all"]["in_spec_pct"]), 3)
        for name, scenario in metrics["scenarios"].items()
    }
    return {"summary": summary, "scenarios_in_spec_pct": per_scenario}


def _value(field_type: Any, text: str) -> Any:
    """``text`` as the field's scalar type (int or float; "none" for an optional bound)."""
    if text.lower() == "none":
        return None
    return int(text) if "int" in str(field_type) and "float" not in str(field_type) else float(text)


def parse_candidates(items: list[str]) -> list[tuple[str, Any]]:
    """``NAME=V1,V2,...`` items → (field, value) pairs, one candidate each; a name that is not a
    scalar :class:`OutlineConfig` field or a value that is not a number is a one-line exit."""
    types = {item.name: item.type for item in fields(OutlineConfig)}
    candidates = []
    for item in items:
        name, _, values = item.partition("=")
        kind = str(types.get(name, ""))
        if not kind or "tuple" in kind or not values:
            raise SystemExit(
                f"--set {item!r}: expected NAME=V1,V2,... with NAME a scalar OutlineConfig field"
            )
        for text in values.split(","):
            try:
                candidates.append((name, _value(types[name], text)))
            except ValueError:
                raise SystemExit(f"--set {item!r}: {text!r} is not a number") from None
    return candidates


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--suite", default="validation", help="suite name or folder (default: validation)")
    parser.add_argument("--cache", type=Path, required=True, help="render cache folder")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=V1,V2,...")
    parser.add_argument(
        "--pipeline", default="hrnet", help="image pipeline refined on the outline (default: hrnet)"
    )
    parser.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument(
        "--final-report",
        action="store_true",
        help="allow the evaluation suite: a run that reports the chosen settings, with no --set",
    )
    parser.add_argument(
        "--no-baseline",
        action="store_true",
        help="run the --set candidates only, not the defaults (a sweep split across processes)",
    )
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    candidates = parse_candidates(args.set)
    if args.pipeline not in BUILDERS or args.pipeline == "oracle":
        raise SystemExit(
            f"--pipeline {args.pipeline!r}: not an image pipeline ({', '.join(sorted(BUILDERS))})"
        )
    suite = load_suite(args.suite)
    if suite.name == EVALUATION_SUITE and not args.final_report:
        raise SystemExit(
            "the evaluation suite reports results; thresholds are chosen on validation (--final-report to report)"
        )
    if args.final_report and candidates:
        raise SystemExit("--final-report runs the chosen settings only; drop --set")
    apply_threads(args.threads)
    cv2.setNumThreads(args.threads)
    base = OutlineConfig(workers=1)
    results: dict[str, Any] = {
        "suite": suite.name,
        "candidates": args.set,
        "pipeline": Variant(args.pipeline, "deck", outline=True).label,
        "defaults": {k: v for k, v in asdict(base).items() if k != "workers"},
        "runs": [],
    }
    if args.no_baseline and not candidates:
        raise SystemExit("--no-baseline runs the --set candidates only; give at least one")
    for name, value in ([] if args.no_baseline else [(None, None)]) + candidates:
        config = base if name is None else replace(base, **{name: value})
        variant = Variant(args.pipeline, "deck", outline=config)
        began = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            target = prepare_output_dir(Path(tmp) / "report", "eval", inputs=[args.cache])
            metrics = evaluate_suite(suite, target, args.cache, [variant], progress=False, log=lambda _: None)
        row = {"field": name, "value": value, **scores(metrics, variant.label)}
        row["seconds"] = round(time.perf_counter() - began, 1)
        results["runs"].append(row)
        print(name or "baseline", value if name else "", row["summary"], file=sys.stderr, flush=True)
        if args.out is not None:  # after each candidate, so a long sweep's finished runs are kept
            write_json(args.out, results)


if __name__ == "__main__":
    main()
