"""Where a board token comes from: a flag, a file, or the environment, in that order.

A token on the command line shows in ``ps`` to every local user; a file (read with
``--token-file`` / ``--board-token-file``, first line) or ``$PATRIOT_BOARD_TOKEN`` does not. A token
file readable by every user is refused (``chmod 600`` it), as ssh refuses such keys.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from patriot.errors import PatriotError

TOKEN_ENV = "PATRIOT_BOARD_TOKEN"


def read_token_file(path: Path, flag: str) -> str:
    """The token on the first line of ``path`` (surrounding white space removed); a missing,
    unreadable, empty or world-readable file is a one-line :class:`PatriotError` naming ``flag``."""
    try:
        mode = path.stat().st_mode
        with path.open(encoding="utf-8") as file:
            first = file.readline().strip()
    except FileNotFoundError:
        raise PatriotError(f"{flag} {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PatriotError(f"{flag} {path}: cannot read it ({exc})") from None
    if mode & stat.S_IROTH:
        raise PatriotError(f"{flag} {path}: readable by every user; chmod 600 {path}")
    if not first:
        raise PatriotError(f"{flag} {path}: its first line is empty; put the token there")
    return first


def resolve_token(token: str | None, token_file: Path | None, flag: str) -> str | None:
    """The token from ``token`` (``--token``), else ``token_file`` (``--token-file``; ``flag`` is
    its name, for errors), else ``$PATRIOT_BOARD_TOKEN``; None when none is given. Both a token and
    a token file is an error."""
    if token and token_file is not None:
        raise PatriotError(f"give the token or {flag}, not both")
    if token:
        return token
    if token_file is not None:
        return read_token_file(token_file, flag)
    return os.environ.get(TOKEN_ENV) or None
