"""The board options of the verbs that feed a board (`patriot track`, `patriot live`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from patriot.board.tokens import TOKEN_ENV, resolve_token
from patriot.errors import PatriotError


def add_board_token_arguments(parser: argparse.ArgumentParser) -> None:
    """``--board-token`` and ``--board-token-file``: the write token of the board ``--board`` names."""
    parser.add_argument(
        "--board-token",
        metavar="TOKEN",
        help=f"board write token (visible in `ps`: prefer --board-token-file or ${TOKEN_ENV})",
    )
    parser.add_argument(
        "--board-token-file",
        type=Path,
        metavar="PATH",
        help=f"read the board token from the first line of PATH (chmod 600; default: ${TOKEN_ENV})",
    )


def board_token(args: argparse.Namespace) -> str:
    """The board token from --board-token, --board-token-file or $PATRIOT_BOARD_TOKEN; a one-line
    error when none is given."""
    token = resolve_token(args.board_token, args.board_token_file, "--board-token-file")
    if not token:
        raise PatriotError(f"--board needs --board-token, --board-token-file or ${TOKEN_ENV}")
    return token
