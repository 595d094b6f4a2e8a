"""``--people-checkpoint`` for the verbs that run the top-down pipelines (track, eval): a people
detector (``patriot train people``) instead of the shipped ``people.pt``."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from patriot.errors import PatriotError
from patriot.models.checkpoint import load_checkpoint

TOP_DOWN = ("hrnet", "encdec")  # the pipelines that take their person and vehicle boxes from it

HELP = (
    "people detector weights (`patriot train people`) for the top-down pipelines (hrnet, encdec) "
    "instead of the shipped people.pt"
)


def add_people_checkpoint_argument(parser: argparse.ArgumentParser, extra_help: str = "") -> None:
    parser.add_argument("--people-checkpoint", type=Path, metavar="CKPT", help=HELP + extra_help)


def check_people_checkpoint(path: Path | None, pipelines: Sequence[str]) -> None:
    """A one-line error, before any work, where ``path`` is given without a top-down pipeline, is
    missing, or is not a people detector's checkpoint."""
    if path is None:
        return
    if not any(name in TOP_DOWN for name in pipelines):
        raise PatriotError("--people-checkpoint goes with a top-down pipeline (hrnet, encdec)")
    if not path.is_file():
        raise PatriotError(f"--people-checkpoint {path}: no such file")
    load_checkpoint(path, "people")  # names a checkpoint of another network
