"""The --force and --yes options of the verbs that write a directory of images."""

from __future__ import annotations

import argparse

from patriot.synth.plan import MAX_BYTES_WITHOUT_YES, MAX_IMAGES_WITHOUT_YES, format_bytes


def add_force_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace an existing --out directory even if it is not a PATRIOT output (all of it is deleted)",
    )


def add_force_yes_arguments(parser: argparse.ArgumentParser) -> None:
    add_force_argument(parser)
    parser.add_argument(
        "--yes",
        action="store_true",
        help=f"go ahead with a plan above {MAX_IMAGES_WITHOUT_YES:,} images or "
        f"{format_bytes(MAX_BYTES_WITHOUT_YES)} (one the free disk cannot hold is refused)",
    )
