"""Render a randomized training/validation dataset of flight-deck scenes, deterministic for a seed.

Each scene draws a deck layout (parked rows of folded-wing aircraft along the edges and packed in
the street, six-pack, corral…, taxiing aircraft, crowded or sparse decks, crew in coloured jerseys,
tow tractors; F/A-18, E-2 and MH-60), the light and weather (sun from dusk to noon, overcast,
haze, wet deck), camera effects (sensor noise, motion blur, exposure, JPEG, a per-camera
calibration error that cameras.json does not contain), a random subset of the rig's cameras and a
burst of 1 … --max-burst time steps at 5 Hz.

Output (built frame by frame in the sibling .DIR.partial, moved into place when complete):
  DIR/train/, DIR/val/   each a dataset directory like `patriot render` writes: cameras.json,
                         frames/<camera>/<frame:06d>.png, truth.jsonl, annotations.json (COCO
                         keypoints; images and truth lines also carry "scene")
  DIR/synth.json         the options and each scene's split, layout, conditions and cameras
  DIR/.patriot-output.json  the marker of a PATRIOT output
An existing DIR is replaced only when it is empty or holds the marker; any other directory is
refused unless --force. Before anything is rendered the most the options can render (every scene
with the longest burst) is printed and refused when the free disk cannot hold it; above 20,000
images or 10 GB it needs --yes.
The last round(scenes × --val-fraction) scenes are the validation split. Scene k depends only on
(seed, k): the same seed always gives the same images, whatever the number of workers.
A stopped run keeps .DIR.partial: the same command again renders only the frames it lacks.
--workers N renders on N local Ray workers, --ray-address joins a Ray cluster.

Example:
  patriot synth --out data/synth --scenes 200 --seed 1
  patriot synth --out data/small --scenes 20 --seed 2 --scale 0.5 --cameras-per-scene 2
  patriot synth --out data/big --scenes 5000 --seed 1 --ray-address auto --yes
  patriot synth --out data/photoreal --scenes 40 --scale 0.3 --renderer blender-fast --perturb-airframes
"""

from __future__ import annotations

import argparse
from pathlib import Path

from patriot.commands.outputs import add_force_yes_arguments
from patriot.commands.workers import add_worker_arguments, workers_from
from patriot.outputs import prepare_output_dir
from patriot.synth.labeller import RENDERERS
from patriot.synth.layouts import ALL_LAYOUTS
from patriot.synth.randomize import SynthOptions, synthesize

HELP = "render a randomized training/validation dataset (COCO keypoints), deterministic for a seed"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="output directory; an existing one is replaced only when empty or a PATRIOT output",
    )
    add_force_yes_arguments(parser)
    parser.add_argument("--scenes", type=int, required=True, metavar="N", help="number of random scenes")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    parser.add_argument(
        "--val-fraction", type=float, default=0.1, help="share of scenes for validation (default 0.1)"
    )
    parser.add_argument("--scale", type=float, default=1.0, help="resolution scale of the rig (default 1)")
    parser.add_argument("--max-burst", type=int, default=3, help="time steps per scene, at most (default 3)")
    parser.add_argument(
        "--cameras-per-scene", type=int, default=3, help="cameras rendered per scene (default 3)"
    )
    parser.add_argument("--rig", default="island", help="camera rig preset or camera file (default island)")
    parser.add_argument(
        "--perturb-airframes",
        action="store_true",
        help="give every aircraft a seeded random airframe (part scales 2-4%% off, stores, antennas, "
        "chocks); recorded in truth.jsonl, keypoints as perturbed",
    )
    parser.add_argument(
        "--renderer",
        choices=RENDERERS,
        default="gl",
        help="back end: gl (OpenGL rasterizer, the default) or Blender Cycles, photoreal and slow: "
        "blender (16 samples) or blender-fast (4 samples, for photoreal training sets; needs pip "
        "install --no-deps bpy==4.5.15)",
    )
    parser.add_argument(
        "--layout",
        choices=ALL_LAYOUTS,
        default=None,
        help="every scene this deck layout instead of the random mix of parked, taxi, crowded and "
        "sparse decks; equipment: a few aircraft among many tractors, fuel trucks and spotting dollies",
    )
    add_worker_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    options = SynthOptions(
        scenes=args.scenes,
        seed=args.seed,
        val_fraction=args.val_fraction,
        scale=args.scale,
        max_burst=args.max_burst,
        cameras_per_scene=args.cameras_per_scene,
        rig=args.rig,
        perturb_airframes=args.perturb_airframes,
        renderer=args.renderer,
        layout=args.layout,
        progress=not args.quiet,
        workers=workers_from(args),
    )
    rig_file = [args.rig] if Path(args.rig).exists() else []
    target = prepare_output_dir(args.out, "synth", force=args.force, inputs=rig_file)
    manifest = synthesize(target, options, yes=args.yes)
    images, annotations = manifest["images"], manifest["annotations"]
    print(
        f"synthesized {options.scenes} scenes: train {images['train']} images / {annotations['train']} "
        f"annotations, val {images['val']} / {annotations['val']} → {args.out}"
    )
    return 0
