"""The evaluation experiment (SPEC 5): run pipelines on a rendered dataset and score them.

Per frame, estimates are matched to the truth (Hungarian on distance, 5 m gate, same class); an
aircraft is in spec when estimated within 1 m and 0.5°, and a missed aircraft is out of spec.
Writes REPORT_DIR/report.md (per pipeline and aircraft: % of frames in spec, median and p95
distance and angle errors, time per frame, false positives per frame, tracking metrics, and the
published prototype's rows), REPORT_DIR/metrics.json and REPORT_DIR/plots/ (error over time).
REPORT_DIR is checked before any pipeline runs: an existing one is replaced only when it is empty or
a PATRIOT output (any other directory is refused unless --force, and so is one that is or holds
the dataset); the report is built in a temporary sibling and moved into place when complete.

examples:
  patriot eval runs/demo/render --pipelines oracle --out runs/report
  patriot eval DIR --pipelines oracle --solvers deck --oracle-noise 0.5,1,2 --out REPORT_DIR
  patriot eval runs/demo/render --pipelines hrnet,encdec --solvers deck --outline both --out REPORT_DIR
"""

from __future__ import annotations

import argparse
from pathlib import Path

from patriot.choices import SOLVERS
from patriot.commands.grouping import add_grouping_argument
from patriot.commands.outputs import add_force_argument
from patriot.commands.runtime_option import add_runtime_argument
from patriot.commands.threads import add_threads_argument, apply_threads
from patriot.errors import PatriotError
from patriot.outputs import prepare_output_dir
from patriot.pipelines.registry import BUILDERS

HELP = "score pipelines against the renderer's truth; writes report.md, metrics.json, plots"
OUTLINE_SETTINGS = {"on": (True,), "off": (False,), "both": (False, True)}


def comma_list(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", type=Path, help="dataset directory (from patriot render)")
    parser.add_argument(
        "--pipelines", required=True, type=comma_list, help=f"comma-separated names ({', '.join(BUILDERS)})"
    )
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="REPORT_DIR",
        help="report directory to write; an existing one is replaced only when empty or a PATRIOT output",
    )
    add_force_argument(parser)
    parser.add_argument(
        "--solvers", type=comma_list, default=list(SOLVERS), help="comma-separated (default: deck,pnp-svd)"
    )
    parser.add_argument(
        "--oracle-noise",
        type=lambda s: [float(x) for x in comma_list(s)],
        default=[0.5, 1.0],
        help="oracle keypoint noise levels σ in px (default: 0.5,1)",
    )
    parser.add_argument(
        "--outline",
        choices=sorted(OUTLINE_SETTINGS),
        default="on",
        help="refine the image pipelines' poses on the aircraft's outline (rows [SOLVER+outline]); "
        "off: the solver's poses (rows [SOLVER]); both: a row group of each (default: on)",
    )
    add_grouping_argument(parser)
    add_runtime_argument(parser)
    parser.add_argument("--seed", type=int, default=0, help="seed for the oracle's noise (default 0)")
    add_threads_argument(parser)


def run(args: argparse.Namespace) -> int:
    from patriot.evaluation.experiment import evaluate_dataset, variants
    from patriot.evaluation.report import format_table

    apply_threads(args.threads)
    for name in args.pipelines:
        if name not in BUILDERS:
            raise PatriotError(f"unknown pipeline {name!r} (available: {', '.join(BUILDERS)})")
    for solver in args.solvers:
        if solver not in SOLVERS:
            raise PatriotError(f"unknown solver {solver!r} (choose from {', '.join(SOLVERS)})")
    target = prepare_output_dir(args.out, "eval", force=args.force, inputs=[args.input])
    results, _ = evaluate_dataset(
        args.input,
        target,
        variants(
            args.pipelines, args.solvers, args.oracle_noise, OUTLINE_SETTINGS[args.outline], args.grouping
        ),
        seed=args.seed,
        runtime=args.runtime,
    )
    print(format_table(results))
    print(f"\nreport: {args.out / 'report.md'}")
    return 0
