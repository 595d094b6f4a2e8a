"""``--grouping`` for the verbs that run the bottom-up pipelines (track, eval)."""

from __future__ import annotations

import argparse

from patriot.choices import DEFAULT_GROUPING, GROUPINGS

HELP = (
    "bottom-up pipelines (pifpaf, higherhrnet): who groups the decoded keypoints into aircraft. "
    "deck (default): each camera's keypoints of a class pooled and grouped by the aircraft model "
    "standing on the deck (two keypoints fix a pose; the pose most keypoints agree with, in all "
    "the cameras, is an aircraft; the tracker's predicted poses are tried too); network: the decoder's instances (pifpaf's CAF, higherhrnet's tags) and their "
    "selection, for a network whose association has been trained as far as its keypoints"
)


def add_grouping_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--grouping", choices=GROUPINGS, default=DEFAULT_GROUPING, help=HELP)
