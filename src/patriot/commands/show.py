"""Draw a dataset's labels over its images, so that a person can check them by eye.

Input: a dataset directory with annotations.json (from `patriot render`, `patriot import`), or a
`patriot synth` directory (its train/ and val/ are both shown).

Output (built in a temporary sibling, moved into place when complete; an existing OUT is replaced
only when it is empty or a PATRIOT output, any other directory is refused unless --force, and so
is an OUT that is or holds the dataset):
  OUT/images/<camera>_<frame>.png   one overlay per chosen image: visible box (class colour),
                                    amodal box (grey), asset id, keypoints — filled green = visible
                                    (v = 2), hollow orange = occluded (v = 1) — and the skeleton
  OUT/sheet_NNN.png                 contact sheets of 9 overlays each
(for a synth directory: OUT/train/... and OUT/val/...). Up to --limit images per directory are
chosen evenly among those with labels, so every camera and the whole time span show.

Example:
  patriot show runs/demo --out runs/demo_overlays --limit 18
"""

from __future__ import annotations

import argparse

from patriot.commands.outputs import add_force_argument
from patriot.synth.overlay import write_overlays

HELP = "draw boxes, keypoints (by visibility) and skeletons over a dataset's images"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", metavar="DIR", help="dataset directory (render, synth or import output)")
    parser.add_argument(
        "--out",
        required=True,
        metavar="OVERLAY_DIR",
        help="output directory; an existing one is replaced only when empty or a PATRIOT output",
    )
    add_force_argument(parser)
    parser.add_argument(
        "--limit", type=int, default=24, metavar="N", help="images per dataset directory (default 24)"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    count = write_overlays(
        args.dataset, args.out, limit=args.limit, progress=not args.quiet, force=args.force
    )
    print(f"wrote {count} overlays and contact sheets → {args.out}")
    return 0
