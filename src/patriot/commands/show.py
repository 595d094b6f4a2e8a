"""Draw a dataset's labels over its images, so that a person can check them by eye.

Input: a dataset directory with annotations.json (from `patriot render`, `patriot import`), or a
`patriot synth` directory (its train/ and val/ are both shown).

Output (built in a temporary sibling, moved into place when complete):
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

from patriot.synth.overlay import write_overlays

HELP = "draw boxes, keypoints (by visibility) and skeletons over a dataset's images"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", metavar="DIR", help="dataset directory (render, synth or import output)")
    parser.add_argument(
        "--out", required=True, metavar="OVERLAY_DIR", help="output directory (replaced if it exists)"
    )
    parser.add_argument(
        "--limit", type=int, default=24, metavar="N", help="images per dataset directory (default 24)"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    count = write_overlays(args.dataset, args.out, limit=args.limit, progress=not args.quiet)
    print(f"wrote {count} overlays and contact sheets → {args.out}")
    return 0
