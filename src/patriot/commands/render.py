"""Render a scripted scenario: every camera of its rig at every frame, with truth and COCO labels.

Input: a scenario file (SPEC 3) or the name of a built-in scenario (two-aircraft-occlusion).
Its keys, with the defaults a missing key takes (an unknown key is an error naming it):
  name (file stem), fps (10), duration_s (last keyframe time), seed (0), deck ("nimitz"),
  rig ("island"; a preset, a camera file relative to the scenario, or inline {"cameras": [...]}),
  environment {sun_elevation_deg 45, sun_azimuth_deg 135 (counter-clockwise from the bow),
               overcast 0.2, haze 0.1, wet 0}  (all but the angles in [0, 1]),
  effects {noise 0, motion_blur_px 0, exposure_ev 0, jpeg_quality 0, calibration_jitter_deg 0,
           calibration_jitter_focal 0},
  assets [{id, class (fa18, e2, mh60, person, tractor, fuel_truck, spotting_dolly), keyframes [{t, x, y, yaw_deg 0}, ...],
           wings ("spread"; or "folded"), side_number (digits, painted on nose and fins),
           paint (livery: navy-grey, dark-grey, light-grey, tan, blue, white, yellow; jersey
           colour for people)}]
Frames are at t = i / fps; poses interpolate linearly, yaw along the shorter arc, and hold
outside the keyframes.

Output directory (built frame by frame in the sibling .DIR.partial, moved into place when complete):
  DIR/cameras.json                     the cameras as calibrated (scaled with --scale)
  DIR/frames/<camera>/<frame:06d>.png  the images
  DIR/truth.jsonl                      every asset's true pose, one line per frame
  DIR/annotations.json                 COCO keypoints: visible boxes, amodal boxes, 17 keypoints
                                       per aircraft as float [x, y, v] (v: 0 outside the image,
                                       1 occluded, 2 visible), pose and asset id per annotation
  DIR/.patriot-output.json             the marker of a PATRIOT output
An existing DIR is replaced only when it is empty or holds the marker; any other directory is
refused unless --force. Before anything is rendered the plan is printed (images, estimated disk)
and refused when the free disk cannot hold it; above 20,000 images or 10 GB it needs --yes.

A stopped render (killed, interrupted, out of disk) keeps .DIR.partial: the same command again
renders only the frames it lacks; other inputs start it afresh. --workers N renders on N local Ray
workers, --ray-address joins a Ray cluster; the images are the same bytes whoever renders them.

Pixel coordinates follow SPEC 1 (pixel (0, 0) is the centre of the top-left pixel). Camera effects
(noise, blur, exposure, JPEG, calibration jitter) come from the scenario's "effects" and are off by
default; calibration jitter moves the camera that takes the pictures, never cameras.json.

Example:
  patriot render two-aircraft-occlusion --out runs/demo --scale 0.5
  patriot render my_scenario.json --out runs/mine --cameras pano_2 pano_3 --max-frames 10
  patriot render two-aircraft-occlusion --out runs/photoreal --renderer blender --max-frames 2
  patriot render two-aircraft-occlusion --out runs/big --workers 2
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from patriot.commands.outputs import add_force_yes_arguments
from patriot.commands.workers import add_worker_arguments, workers_from
from patriot.outputs import prepare_output_dir
from patriot.synth.dataset import RENDERERS, RenderOptions, render_scenario
from patriot.synth.scenario import builtin_scenarios, load_scenario

HELP = "render a scripted scenario into frames, truth.jsonl and COCO annotations"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenario",
        metavar="SCENARIO",
        help=f"scenario JSON file, or a built-in name ({', '.join(builtin_scenarios())})",
    )
    parser.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="output dataset directory; an existing one is replaced only when empty or a PATRIOT output",
    )
    add_force_yes_arguments(parser)
    parser.add_argument(
        "--scale",
        type=float,
        default=1.0,
        help="resolution scale, e.g. 0.5 renders the 1920×1080 rig at 960×540 with K scaled to match (default 1)",
    )
    parser.add_argument("--cameras", nargs="+", metavar="NAME", help="render only these cameras of the rig")
    parser.add_argument("--max-frames", type=int, metavar="N", help="render only the first N frames")
    parser.add_argument(
        "--renderer",
        choices=RENDERERS,
        default="gl",
        help="back end: gl (OpenGL rasterizer, the default, for bulk data) or blender (Cycles path "
        "tracer, photoreal, 17–36 s per frame: for validation and photoreal subsets; needs "
        "pip install --no-deps bpy==4.5.15); blender-fast: Cycles with 4 samples instead of 16",
    )
    add_worker_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    workers = workers_from(args)
    scenario_file = [args.scenario] if Path(args.scenario).exists() else []
    target = prepare_output_dir(args.out, "render", force=args.force, inputs=scenario_file)
    scenario = load_scenario(args.scenario)
    if not scenario.assets:
        print(
            f"patriot render: warning: {args.scenario}: no assets; the frames show an empty deck",
            file=sys.stderr,
        )
    options = RenderOptions(
        scale=args.scale,
        cameras=args.cameras,
        max_frames=args.max_frames,
        progress=not args.quiet,
        renderer=args.renderer,
        workers=workers,
    )
    summary = render_scenario(scenario, target, options, yes=args.yes)
    print(
        f"rendered {summary.frames} frames × {len(summary.cameras)} cameras = {summary.images} images, "
        f"{summary.annotations} annotations → {summary.out_dir}"
    )
    return 0
