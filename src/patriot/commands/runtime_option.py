"""``--runtime`` for the verbs that run pipelines (track, eval): torch or ONNX Runtime."""

from __future__ import annotations

import argparse

from patriot.runtime import DEFAULT_RUNTIME, RUNTIMES

HELP = (
    "where the networks run: onnx (ONNX Runtime; each checkpoint is exported to the user cache on "
    f"first use and checked against torch) or torch (default: {DEFAULT_RUNTIME})"
)


def add_runtime_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--runtime", choices=RUNTIMES, default=DEFAULT_RUNTIME, help=HELP)
