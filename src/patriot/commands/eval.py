"""The evaluation experiment (SPEC 5): run pipelines on a rendered dataset, or on every scenario of
a suite, and score them.

Per frame, estimates are matched to the truth (Hungarian on distance, 5 m gate, same class); an
aircraft is in spec when estimated within 1 m and 0.5°, and a missed aircraft is out of spec.
Writes REPORT_DIR/report.md (per pipeline and aircraft: % of frames in spec, median and p95
distance and angle errors, time per frame, false positives per frame, tracking metrics, the
aircraft type confusion, and the published prototype's rows), REPORT_DIR/metrics.json and
REPORT_DIR/plots/ (error over time). REPORT_DIR is checked before any pipeline runs: an existing
one is replaced only when it is empty or a PATRIOT output (any other directory is refused unless
--force, and so is one that is or holds the dataset); the report is built in a temporary sibling
and moved into place when complete.

With --suite NAME (instead of DIR): every scenario of a built-in suite (validation: where
thresholds may be chosen; evaluation: what is reported, never tuned on) or of a suite folder is
rendered into a cache (--cache, default REPORT_DIR's parent/render-cache; one folder per scenario
named by a hash of its content, reused while the scenario, rig and scale are unchanged; the cache
never deletes anything), every pipeline runs on it, and ONE report is written: REPORT_DIR/report.md
(the suite summary, then a table per scenario) and REPORT_DIR/metrics.json (per scenario, pipeline
and aircraft: in-spec %, median/p95 errors, false aircraft per step, ID switches, type confusion).
--rig RIG renders every scenario of the suite through another rig (a preset: island, island-plus;
or a camera file) instead of the one its file names, to compare rigs on the same scenes.

examples:
  patriot eval runs/demo/render --pipelines oracle --out runs/report
  patriot eval --suite validation --pipelines oracle,hrnet --solvers deck --out runs/suite-validation
  patriot eval --suite validation --rig island-plus --pipelines oracle --solvers deck --out runs/val-plus
  patriot eval DIR --pipelines oracle --solvers deck --oracle-noise 0.5,1,2 --out REPORT_DIR
  patriot eval runs/demo/render --pipelines hrnet,encdec --solvers deck --outline both --out REPORT_DIR
  patriot eval runs/demo/render --pipelines pifpaf --checkpoint src/patriot/weights/pifpaf_shufflenet.pt \\
      --solvers deck --out REPORT_DIR
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from patriot.choices import SOLVERS
from patriot.commands.grouping import add_grouping_argument
from patriot.commands.outputs import add_force_argument
from patriot.commands.people_option import add_people_checkpoint_argument, check_people_checkpoint
from patriot.commands.runtime_option import add_runtime_argument
from patriot.commands.threads import add_threads_argument, apply_threads
from patriot.errors import PatriotError
from patriot.geometry.rigs import rig_names
from patriot.outputs import prepare_output_dir
from patriot.pipelines.registry import BUILDERS
from patriot.synth.suites import BUILTIN_SUITES

if TYPE_CHECKING:
    from patriot.evaluation.experiment import Variant

HELP = "score pipelines against the renderer's truth; writes report.md, metrics.json, plots"
OUTLINE_SETTINGS = {"on": (True,), "off": (False,), "both": (False, True)}


def comma_list(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "input", type=Path, nargs="?", help="dataset directory (from patriot render); or give --suite"
    )
    parser.add_argument(
        "--suite",
        metavar="NAME",
        help=f"a scenario suite instead of a dataset: {', '.join(BUILTIN_SUITES)}, or a suite folder / its suite.json",
    )
    parser.add_argument(
        "--cache",
        type=Path,
        metavar="DIR",
        help="with --suite: where the scenarios are rendered (default: REPORT_DIR's parent/render-cache)",
    )
    parser.add_argument(
        "--rig",
        metavar="RIG",
        help=f"with --suite: see every scenario through this rig ({', '.join(rig_names())}, or a camera "
        "file) instead of the one its file names",
    )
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
    parser.add_argument(
        "--checkpoint",
        type=Path,
        metavar="CKPT",
        help="weights for the one network pipeline of --pipelines instead of its shipped file (e.g. "
        "src/patriot/weights/pifpaf_shufflenet.pt for pifpaf on a ShuffleNetV2); its rows are named "
        "after the file",
    )
    parser.add_argument(
        "--detector-checkpoint",
        type=Path,
        metavar="CKPT",
        help="detector weights for the top-down pipelines of --pipelines (hrnet, encdec) instead of "
        "the shipped detector.pt; their rows name it",
    )
    add_people_checkpoint_argument(parser, "; their rows name it")
    add_runtime_argument(parser)
    parser.add_argument("--seed", type=int, default=0, help="seed for the oracle's noise (default 0)")
    add_threads_argument(parser)


def run(args: argparse.Namespace) -> int:
    from patriot.evaluation.experiment import evaluate_dataset, variants
    from patriot.evaluation.report import format_ground_table, format_table

    if (args.input is None) == (args.suite is None):
        raise PatriotError("give exactly one of DIR (a rendered dataset) and --suite NAME")
    if args.cache is not None and args.suite is None:
        raise PatriotError("--cache goes with --suite (a dataset DIR is already rendered)")
    if args.rig is not None and args.suite is None:
        raise PatriotError("--rig goes with --suite (a dataset DIR is already rendered with its cameras)")
    apply_threads(args.threads)
    for name in args.pipelines:
        if name not in BUILDERS:
            raise PatriotError(f"unknown pipeline {name!r} (available: {', '.join(BUILDERS)})")
    for solver in args.solvers:
        if solver not in SOLVERS:
            raise PatriotError(f"unknown solver {solver!r} (choose from {', '.join(SOLVERS)})")
    if args.checkpoint is not None:
        networks = [name for name in args.pipelines if name != "oracle"]
        if len(networks) != 1:
            raise PatriotError(
                f"--checkpoint goes with exactly one network pipeline, got {networks or 'none'}"
            )
        if not args.checkpoint.is_file():
            raise PatriotError(f"--checkpoint {args.checkpoint}: no such file")
    if args.detector_checkpoint is not None:
        top_down = [name for name in args.pipelines if name in ("hrnet", "encdec")]
        if not top_down:
            raise PatriotError("--detector-checkpoint goes with a top-down pipeline (hrnet, encdec)")
        if not args.detector_checkpoint.is_file():
            raise PatriotError(f"--detector-checkpoint {args.detector_checkpoint}: no such file")
    check_people_checkpoint(args.people_checkpoint, args.pipelines)
    rows = variants(
        args.pipelines,
        args.solvers,
        args.oracle_noise,
        OUTLINE_SETTINGS[args.outline],
        args.grouping,
        checkpoint=args.checkpoint,
        detector_checkpoint=args.detector_checkpoint,
        people_checkpoint=args.people_checkpoint,
    )
    if args.suite is not None:
        return _run_suite(args, rows)
    target = prepare_output_dir(args.out, "eval", force=args.force, inputs=[args.input])
    results, _, ground = evaluate_dataset(args.input, target, rows, seed=args.seed, runtime=args.runtime)
    print(format_table(results))
    if any(ground.values()):
        print(f"\n{format_ground_table(ground)}")
    print(f"\nreport: {args.out / 'report.md'}")
    return 0


def _run_suite(args: argparse.Namespace, rows: list[Variant]) -> int:
    from patriot.evaluation.report import text_table
    from patriot.evaluation.suite import evaluate_suite
    from patriot.evaluation.suite_report import SUMMARY_COLUMNS, summary_rows
    from patriot.synth.suites import load_suite, with_rig

    suite = load_suite(args.suite)
    if args.rig is not None:
        suite = with_rig(suite, args.rig)
    cache_dir = args.cache if args.cache is not None else args.out.parent / "render-cache"
    target = prepare_output_dir(
        args.out, "eval", force=args.force, inputs=[cache_dir, suite.index_path.parent]
    )
    command = " ".join(["patriot eval --suite", args.suite, "--pipelines", ",".join(args.pipelines)])
    if args.rig is not None:
        command = command.replace(" --pipelines", f" --rig {args.rig} --pipelines", 1)
    command += f" --solvers {','.join(args.solvers)} --outline {args.outline}"
    if args.checkpoint is not None:
        command += f" --checkpoint {args.checkpoint}"
    if args.detector_checkpoint is not None:
        command += f" --detector-checkpoint {args.detector_checkpoint}"
    if args.people_checkpoint is not None:
        command += f" --people-checkpoint {args.people_checkpoint}"
    if "oracle" in args.pipelines:
        command += f" --oracle-noise {','.join(f'{n:g}' for n in args.oracle_noise)} --seed {args.seed}"
    metrics = evaluate_suite(
        suite, target, cache_dir, rows, seed=args.seed, runtime=args.runtime, notes=[f"Command: `{command}`."]
    )
    print(text_table(SUMMARY_COLUMNS, summary_rows(metrics["summary"])))
    print(f"\nreport: {args.out / 'report.md'}")
    return 0
