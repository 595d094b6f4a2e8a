"""The synthetic-vs-real training experiment: a photoreal "real" stand-in domain, the keypoint
networks trained four ways, scored on a held-out "real" test clip and its synthetic twin.

  patriot experiment sim2real --out DIR

Stages (each kept in DIR; the same command again resumes after the last one done, and a stage
whose options changed is done again with every stage after it):
  DIR/data/real/{train,val}    the "real" training set: random scenes rendered in Blender Cycles
                               (blender-fast: 4 samples, denoised; weathered paint, puddles) with
                               perturbed airframes (part scales 2-4 % off, stores, antennas,
                               chocks) and random camera effects; or --real-data DIR instead
  DIR/data/synthetic_mix/train --mix-scenes random scenes through the OpenGL renderer, nominal
                               airframes (data D's generator), for the mixed regime
  DIR/data/real_test           the "real" test clip: synth/scenarios/sim2real/clip.json (three
                               aircraft, crew, a tractor) in Cycles, perturbed airframes, a
                               noisier, blurred, JPEG-compressed camera
  DIR/data/synthetic_test      the same clip through the OpenGL renderer, nominal airframes
  DIR/train/NETWORK-REGIME.pt  real: from scratch on the real set (--scratch-epochs);
                               synthetic+real: the shipped weights (trained on synthetic data
                               only: the synthetic regime) fine-tuned on it (patriot train
                               --init, --epochs); synthetic+real-mixed: the shipped weights
                               fine-tuned on the real set and the synthetic mix in the same
                               batches (patriot train --data REAL MIX --init, --epochs)
  DIR/scores/CLIP/*.json       per clip, network and regime: keypoint OKS AP, pixel errors,
                               detections per image and their confidence, pose rows without the
                               outline refinement, with it on the nominal mesh and on the true one
  DIR/report.md, DIR/metrics.json ({"regimes": {"synthetic": {"oks_ap", "in_spec_pct", ...},
                               "real": ..., "synthetic+real": ..., "synthetic+real-mixed": ...},
                               "training": {...}, "targets": [...]}), DIR/plots/
An existing DIR is used only when it is empty or a PATRIOT output; any other is refused unless
--force. Needs bpy for the Cycles renders (pip install --no-deps bpy==4.5.15).

The defaults are small, for a CPU: 20 scenes × 3 cameras of real training images at scale 0.3
(the Cycles renders: about 25 min on two cores), a 10-frame × 2-camera test clip, 6 epochs of
fine-tuning and 20 from scratch. The full size of the
prototype's experiment is about a tenth of the synthetic set, e.g. --real-scenes 115 (≈ 340
images beside data D's 3429) --scale 0.5 --epochs 30 --test-frames 0 (every frame).

Example:
  patriot experiment sim2real --out runs/sim2real --threads 1
  patriot experiment sim2real --out runs/s2r_cvat --real-data data/real_cvat --networks hrnet
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from patriot.commands.outputs import add_force_argument
from patriot.commands.threads import add_threads_argument, apply_threads, positive_int

HELP = "the synthetic-vs-real training experiment (sim2real): report.md, metrics.json, plots"
EXPERIMENTS = ("sim2real",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from patriot.evaluation.sim2real import NETWORKS, Sim2RealConfig

    d = Sim2RealConfig(out=Path("."))
    parser.add_argument("experiment", choices=EXPERIMENTS, help="which experiment (sim2real)")
    parser.add_argument(
        "--out", required=True, metavar="DIR", help="the experiment's directory (kept between runs: resumes)"
    )
    add_force_argument(parser)
    parser.add_argument(
        "--scale", type=float, default=d.scale, help=f"resolution scale of every render (default {d.scale})"
    )
    parser.add_argument(
        "--real-scenes",
        type=int,
        default=d.real_scenes,
        metavar="N",
        help=f"random scenes of the real training set, one time step each (default {d.real_scenes})",
    )
    parser.add_argument(
        "--cameras-per-scene",
        type=int,
        default=d.cameras_per_scene,
        metavar="N",
        help=f"cameras rendered per real scene (default {d.cameras_per_scene})",
    )
    parser.add_argument(
        "--real-val-fraction",
        type=float,
        default=d.real_val_fraction,
        help=f"share of the real scenes for the training's validation (default {d.real_val_fraction})",
    )
    parser.add_argument(
        "--real-data",
        type=Path,
        metavar="DIR",
        help="a COCO keypoints dataset to use as the real training set instead of rendering one "
        "(DIR/train and DIR/val as patriot synth writes, or one dataset as patriot import writes)",
    )
    parser.add_argument(
        "--test-frames",
        type=int,
        default=d.test_frames,
        metavar="N",
        help=f"frames of the test clip (default {d.test_frames}; 0: all of them)",
    )
    parser.add_argument(
        "--test-cameras",
        nargs="+",
        default=list(d.test_cameras),
        metavar="NAME",
        help=f"cameras of the test clip (default {' '.join(d.test_cameras)})",
    )
    parser.add_argument(
        "--networks",
        nargs="+",
        default=list(d.networks),
        choices=sorted(NETWORKS),
        help="keypoint networks, the first one's numbers head metrics.json (default hrnet pifpaf)",
    )
    parser.add_argument(
        "--epochs",
        type=int,
        default=d.epochs,
        help=f"epochs of the fine-tuning regimes, synthetic+real and the mixed one (default {d.epochs})",
    )
    parser.add_argument(
        "--scratch-epochs",
        type=int,
        default=d.scratch_epochs,
        help=f"epochs of the real regime, from scratch (default {d.scratch_epochs})",
    )
    parser.add_argument(
        "--mix-scenes",
        type=int,
        default=d.mix_scenes,
        metavar="N",
        help="random scenes of the synthetic images the mixed regime trains on beside the real set, "
        f"× --cameras-per-scene (default {d.mix_scenes})",
    )
    parser.add_argument(
        "--scratch-lr",
        type=float,
        default=d.scratch_lr,
        help=f"peak lr from scratch (default {d.scratch_lr:g})",
    )
    parser.add_argument(
        "--finetune-lr",
        type=float,
        default=d.finetune_lr,
        help=f"peak lr fine-tuning the shipped weights (default {d.finetune_lr:g})",
    )
    parser.add_argument(
        "--warmup-steps",
        type=positive_int,
        default=d.warmup_steps,
        help=f"linear warm-up steps of each training (default {d.warmup_steps})",
    )
    parser.add_argument(
        "--seed", type=int, default=d.seed, help=f"seed of renders and training (default {d.seed})"
    )
    parser.add_argument(
        "--renderer",
        choices=("blender", "blender-fast"),
        default=d.renderer,
        help=f"Cycles back end of the real images (default {d.renderer}: 4 samples; blender: 16)",
    )
    add_threads_argument(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bars (stage lines still printed)")


def run(args: argparse.Namespace) -> int:
    from patriot.cli import main
    from patriot.evaluation.sim2real import Sim2RealConfig, run_experiment
    from patriot.evaluation.sim2real_report import write_sim2real_report

    config = Sim2RealConfig(
        out=Path(args.out),
        scale=args.scale,
        real_scenes=args.real_scenes,
        cameras_per_scene=args.cameras_per_scene,
        real_val_fraction=args.real_val_fraction,
        real_data=args.real_data,
        test_frames=None if args.test_frames == 0 else args.test_frames,
        test_cameras=tuple(args.test_cameras),
        networks=tuple(dict.fromkeys(args.networks)),
        epochs=args.epochs,
        scratch_epochs=args.scratch_epochs,
        mix_scenes=args.mix_scenes,
        scratch_lr=args.scratch_lr,
        finetune_lr=args.finetune_lr,
        warmup_steps=args.warmup_steps,
        seed=args.seed,
        threads=args.threads,
        renderer=args.renderer,
        force=args.force,
        progress=not args.quiet,
    )
    apply_threads(args.threads)

    def train(arguments: list[str]) -> int:
        status = main(arguments)
        apply_threads(args.threads)  # the scoring after it runs on the experiment's threads
        return status

    scores, datasets = run_experiment(config, train)
    print("patriot experiment sim2real: writing the report", file=sys.stderr, flush=True)
    metrics = write_sim2real_report(config.out, config, scores, datasets)
    for regime, row in metrics["regimes"].items():
        print(f"{regime}: OKS AP {row['oks_ap']:.3f}, in spec {row['in_spec_pct'] or 0:.1f} %")
    met = sum(t["met"] for t in metrics["targets"])
    print(f"targets met: {met} of {len(metrics['targets'])} → {Path(args.out) / 'report.md'}")
    return 0
