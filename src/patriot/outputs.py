"""Where the verbs write: output directories and files, checked before any work starts.

A verb that writes a directory (``--out DIR``) never deletes a directory it did not write. An
existing ``DIR`` is replaced only when it is empty, when it holds a PATRIOT output (the marker file
:data:`MARKER` that every such verb writes), or with ``--force``. The new directory is built in a
temporary sibling and renamed into place when complete, so a crash leaves the old output (or
nothing), never a half-written one.

A verb that writes a file (``--out FILE``) checks that it is not a directory, that it can be
created, and that it is not one of the verb's inputs, before the run; the file itself is written
atomically by :func:`patriot.io.atomic_open`.

Every problem is a one-line :class:`~patriot.errors.PatriotError`.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from patriot import __version__
from patriot.errors import PatriotError
from patriot.io import atomic_directory, write_json

MARKER = ".patriot-output.json"  # in every output directory a verb writes: {"written_by": ..., ...}


@dataclass(frozen=True)
class OutputDir:
    """An output directory that passed :func:`prepare_output_dir`: where, by which verb, forced."""

    path: Path  # absolute
    verb: str  # e.g. "render": recorded in the marker
    force: bool = False  # replace an existing directory even if no PATRIOT verb wrote it
    flag: str = "--out"  # the option that named it, for messages


def is_patriot_output(path: Path) -> bool:
    """Whether directory ``path`` holds the marker that PATRIOT's verbs write into their outputs."""
    return (path / MARKER).is_file()


def _absolute(path: str | Path) -> Path:
    """The absolute path with links resolved: a linked output is replaced where it really is."""
    return Path(os.path.realpath(Path(path).expanduser()))


def _inside(child: Path, parent: Path) -> bool:
    """Whether ``child`` is ``parent`` or lies below it (both absolute)."""
    return child == parent or parent in child.parents


def _writable_ancestor(path: Path, flag: str) -> None:
    """The nearest existing ancestor of ``path`` must be a directory this process may write in."""
    ancestor = path.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise PatriotError(f"{flag} {path}: {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise PatriotError(f"{flag} {path}: no permission to write in {ancestor}")


def _check_not_inputs(path: Path, inputs: Iterable[str | Path | None], flag: str, directory: bool) -> None:
    for item in inputs:
        if item is None:
            continue
        source = _absolute(item)
        if source == path or (directory and _inside(source, path)):
            what = "is" if source == path else "contains"
            raise PatriotError(f"{flag} {path}: {what} the input {item}; write the output elsewhere")


def prepare_output_dir(
    path: str | Path,
    verb: str,
    *,
    force: bool = False,
    inputs: Iterable[str | Path | None] = (),
    flag: str = "--out",
) -> OutputDir:
    """Check an output directory before any work; nothing is written.

    Refused: a path that is a file; the root, the home or the current directory or one that
    contains it (replacing it would pull the ground from under the shell); a directory that is,
    or contains, one of ``inputs``; an existing non-empty directory without :data:`MARKER`, unless
    ``force``; a place where the directory cannot be created.
    """
    target = _absolute(path)
    if target == Path(target.anchor) or target == _absolute(Path.home()):
        raise PatriotError(f"{flag} {path}: refusing to replace {target}; name a new directory")
    if _inside(_absolute(Path.cwd()), target):
        raise PatriotError(
            f"{flag} {path}: is or contains the current directory; name a new directory, e.g. {flag} out"
        )
    _check_not_inputs(target, inputs, flag, directory=True)
    if target.exists():
        if not target.is_dir():
            raise PatriotError(f"{flag} {path}: exists and is not a directory")
        if not force and not is_patriot_output(target) and _non_empty(target):
            raise PatriotError(
                f"{flag} {path}: exists and is not a PATRIOT output (no {MARKER}); "
                "choose a new directory, or pass --force to replace it and everything in it"
            )
    _writable_ancestor(target, flag)
    return OutputDir(target, verb, force, flag)


def _non_empty(path: Path) -> bool:
    try:
        with os.scandir(path) as entries:
            return any(True for _ in entries)
    except OSError as exc:
        raise PatriotError(f"{path}: cannot read ({exc.strerror})") from None


def _marker(target: OutputDir) -> dict[str, str]:
    return {"written_by": f"patriot {target.verb}", "patriot_version": __version__}


@contextlib.contextmanager
def output_directory(target: OutputDir) -> Iterator[Path]:
    """Build ``target`` in a temporary sibling (yielded), marked, and rename it into place on success.

    The checks of :func:`prepare_output_dir` are made again just before the old directory is
    replaced, in case something else wrote there meanwhile; on any failure the temporary directory
    is removed and an existing output is left as it was.
    """
    try:
        with atomic_directory(target.path) as tmp:
            yield tmp
            write_json(tmp / MARKER, _marker(target))
            prepare_output_dir(target.path, target.verb, force=target.force, flag=target.flag)
    except OSError as exc:
        raise PatriotError(f"{exc.filename or target.path}: {exc.strerror or exc}") from None


def mark_output_dir(target: OutputDir) -> None:
    """Create ``target`` in place (kept if it exists) and mark it as a PATRIOT output.

    For a directory a verb fills bit by bit and keeps between runs (``patriot demo``'s workdir).
    """
    try:
        target.path.mkdir(parents=True, exist_ok=True)
        write_json(target.path / MARKER, _marker(target))
    except OSError as exc:
        raise PatriotError(f"{exc.filename or target.path}: {exc.strerror or exc}") from None


def check_output_file(
    path: str | Path, *, inputs: Iterable[str | Path | None] = (), flag: str = "--out"
) -> Path:
    """Check a file to be written before any work: not a directory, not an input, creatable.

    An existing file is replaced (atomically, when written). Returns the path as given.
    """
    path = Path(path)
    target = _absolute(path)
    if target.is_dir():
        raise PatriotError(f"{flag} {path}: is a directory; name a file to write there instead")
    _check_not_inputs(target, inputs, flag, directory=False)
    if target.exists() and not os.access(target.parent, os.W_OK | os.X_OK):
        raise PatriotError(f"{flag} {path}: no permission to write in {target.parent}")
    _writable_ancestor(target, flag)
    return path
