"""The outline as type evidence (:mod:`patriot.pipelines.outline_types`) on a scenario suite: an
image pipeline (``hrnet`` unless ``--pipeline``; deck solver, outline on) over the whole suite with
the rival types' outline fits off and on at each candidate cap of their evidence.

    PYTHONPATH=src .venv/bin/python benchmarks/outline_types.py --suite validation \\
        --cache /tmp/kp/cache --threads 1 --max-log-odds 3 \\
        --add "off=runs/val-base/metrics.json" \\
        --out benchmarks/results/outline_types_validation.json

``--max-log-odds off,3,1``: one run per entry ("off": the comparison off, the shipped defaults
otherwise; a number: the comparison on with that ``OutlineTypesConfig.max_log_odds``).
``--mismatched off``: the on runs compare types only where the track is unsure (not where the
own type's outline is a mismatch). ``--add NAME=METRICS``: a row from a ``patriot eval --suite ... --outline on`` run's
``metrics.json`` of the same pipeline instead of running it again (the suite must match).
Per row: the suite's % of aircraft steps with the right type (of those matched to an estimate),
false aircraft per step, ID switches, % in spec, and each scenario's in-spec % and type right %.

The cap is chosen here, on the validation suite; the evaluation suite, where results are reported,
is refused (thresholds are never chosen on what is reported). The refiner searches on one thread
(``workers=1``): the poses do not depend on the number.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import cv2

from patriot.commands.threads import apply_threads, positive_int
from patriot.evaluation.experiment import Variant
from patriot.evaluation.suite import evaluate_suite
from patriot.io import write_json
from patriot.outputs import prepare_output_dir
from patriot.pipelines.outline_config import OutlineConfig
from patriot.pipelines.outline_types_config import OutlineTypesConfig
from patriot.pipelines.registry import BUILDERS
from patriot.synth.suites import load_suite

EVALUATION_SUITE = "evaluation"


def _type_right_pct(confusion: dict[str, Any]) -> float | None:
    """% of matched aircraft steps reported as their true type."""
    matched = confusion.get("matched") or 0
    return round(100.0 * confusion["correct"] / matched, 3) if matched else None


def scores(metrics: dict[str, Any], label: str) -> dict[str, Any]:
    """The suite summary of ``label`` and each scenario's in-spec % and type right %."""
    summary = metrics["summary"][label]
    out: dict[str, Any] = {
        "type_right_pct": _type_right_pct(summary["type_confusion"]),
        "false_aircraft_per_step": round(float(summary["false_aircraft_per_step"]), 4),
        "id_switches": int(summary["id_switches"]),
        "in_spec_pct": round(float(summary["in_spec_pct"]), 3),
        "type_confusion": summary["type_confusion"],
    }
    out["scenarios"] = {
        name: {
            "in_spec_pct": round(float(scenario["pipelines"][label]["all"]["in_spec_pct"]), 3),
            "type_right_pct": _type_right_pct(scenario["pipelines"][label]["type_confusion"]),
            "false_aircraft_per_step": round(
                float(scenario["pipelines"][label]["false_aircraft_per_step"]), 4
            ),
        }
        for name, scenario in metrics["scenarios"].items()
    }
    return out


def parse_caps(text: str) -> list[float | None]:
    """``off,3,1`` → [None, 3.0, 1.0]; anything else is a one-line exit."""
    caps: list[float | None] = []
    for item in text.split(","):
        if item.strip().lower() == "off":
            caps.append(None)
            continue
        try:
            value = float(item)
        except ValueError:
            raise SystemExit(f"--max-log-odds: {item!r} is neither 'off' nor a number") from None
        if not value > 0:
            raise SystemExit(f"--max-log-odds: {item!r} must be > 0")
        caps.append(value)
    return caps


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--suite", default="validation", help="suite name or folder (default: validation)")
    parser.add_argument("--cache", type=Path, required=True, help="render cache folder")
    parser.add_argument("--max-log-odds", default="", help="comma-separated: off or caps in nats")
    parser.add_argument("--add", action="append", default=[], metavar="NAME=METRICS_JSON")
    parser.add_argument(
        "--mismatched",
        choices=("on", "off"),
        default="on" if OutlineTypesConfig().compare_mismatched else "off",
        help="the on runs' compare_mismatched: compare every type where the own outline is a mismatch",
    )
    parser.add_argument("--pipeline", default="hrnet", help="image pipeline (default: hrnet)")
    parser.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    caps = parse_caps(args.max_log_odds) if args.max_log_odds else []
    if args.pipeline not in BUILDERS or args.pipeline == "oracle":
        raise SystemExit(
            f"--pipeline {args.pipeline!r}: not an image pipeline ({', '.join(sorted(BUILDERS))})"
        )
    suite = load_suite(args.suite)
    if suite.name == EVALUATION_SUITE:
        raise SystemExit("the evaluation suite reports results; the cap is chosen on validation")
    added = []
    for item in args.add:
        name, _, path = item.partition("=")
        if not name or not path or not Path(path).is_file():
            raise SystemExit(f"--add {item!r}: expected NAME=METRICS_JSON naming a file")
        metrics = json.loads(Path(path).read_text())
        if metrics.get("suite") != suite.name:
            raise SystemExit(f"--add {item!r}: a run of suite {metrics.get('suite')!r}, not {suite.name!r}")
        added.append((name, path, metrics))
    apply_threads(args.threads)
    cv2.setNumThreads(args.threads)
    label = Variant(args.pipeline, "deck", outline=True).label
    results: dict[str, Any] = {
        "suite": suite.name,
        "pipeline": label,
        "defaults": asdict(OutlineTypesConfig()),
        "runs": [],
    }
    for name, path, metrics in added:
        results["runs"].append({"run": name, "from": path, **scores(metrics, label)})
    for cap in caps:
        mismatched = args.mismatched == "on"
        types = (
            OutlineTypesConfig()
            if cap is None
            else OutlineTypesConfig(enabled=True, max_log_odds=cap, compare_mismatched=mismatched)
        )
        variant = Variant(args.pipeline, "deck", outline=replace(OutlineConfig(workers=1), types=types))
        began = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            target = prepare_output_dir(Path(tmp) / "report", "eval", inputs=[args.cache])
            metrics = evaluate_suite(suite, target, args.cache, [variant], progress=False, log=lambda _: None)
        name = "off" if cap is None else f"max_log_odds={cap:g}" + ("" if mismatched else ", mismatched off")
        row = {"run": name, **scores(metrics, variant.label)}
        row["seconds"] = round(time.perf_counter() - began, 1)
        results["runs"].append(row)
        print(
            row["run"],
            {k: row[k] for k in ("type_right_pct", "false_aircraft_per_step", "in_spec_pct")},
            file=sys.stderr,
            flush=True,
        )
        if args.out is not None:  # after each run, so a long one's finished rows are kept
            write_json(args.out, results)
    if args.out is not None:
        write_json(args.out, results)


if __name__ == "__main__":
    main()
