"""The ``patriot`` command: one verb per job (SPEC 4), each in its own module under ``commands/``.

A command module defines ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``.
Bad input raises :class:`patriot.errors.PatriotError`, printed here as one line with exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from patriot import __version__
from patriot.errors import PatriotError

# Verb → its module under patriot.commands, in the order of the data flow. Add a verb when it works.
COMMAND_MODULES: dict[str, str] = {
    "render": "render",
    "synth": "synth",
    "show": "show",
    "import": "import_footage",  # a module cannot be named after the keyword
    "calibrate": "calibrate",
    "train": "train",
    "export": "export",
    "coverage": "coverage",
    "track": "track",
    "live": "live",
    "eval": "eval",
    "experiment": "experiment",
    "board": "board",
    "demo": "demo",
}
COMMANDS: tuple[str, ...] = tuple(COMMAND_MODULES)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="patriot",
        description="PATRIOT: track aircraft, people and equipment on a carrier flight deck from the "
        "ship's cameras and keep a digital Ouija board live.",
        epilog="Run 'patriot VERB --help' for what each verb does, its inputs and outputs.",
    )
    parser.add_argument("--version", action="version", version=f"patriot {__version__}")
    verbs = parser.add_subparsers(dest="verb", metavar="VERB")
    for name, module_name in COMMAND_MODULES.items():
        module = importlib.import_module(f"patriot.commands.{module_name}")
        sub = verbs.add_parser(
            name,
            help=module.HELP,
            description=module.__doc__,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(sub)
        sub.set_defaults(run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "run", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.run(args) or 0)
    except PatriotError as exc:
        print(f"patriot {args.verb}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"patriot {args.verb}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
