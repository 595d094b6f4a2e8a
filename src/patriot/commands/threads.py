"""``--threads`` for the verbs that run networks (train, track, eval): torch's CPU thread count."""

from __future__ import annotations

import argparse

HELP = (
    "torch CPU threads (default: torch's choice, one per core). Give 1 when another job shares "
    "the cores: more OpenMP threads than free cores spin and can slow a time step 10-20x"
)


def positive_int(text: str) -> int:
    """argparse type: an integer ≥ 1 (else argparse's one-line usage error)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def add_threads_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--threads", type=positive_int, metavar="N", help=HELP)


def apply_threads(threads: int | None) -> None:
    """Set torch's intra-op thread count when given (torch imported only then)."""
    if threads:
        import torch

        torch.set_num_threads(threads)
