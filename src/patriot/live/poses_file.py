"""A poses file written line by line during a live run, complete only when the run ends cleanly.

Lines go to ``OUT.partial`` and are flushed as they are made, so a crash or a kill keeps every
record written before it under a name that does not look complete; :meth:`LivePosesFile.finish`
syncs the file and renames it to ``OUT``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from types import TracebackType
from typing import Any


class LivePosesFile:
    """Append poses records to ``path`` (JSON lines) as they come."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.partial = self.path.with_name(self.path.name + ".partial")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._handle = open(self.partial, "w", encoding="utf-8")  # noqa: SIM115 (held for the run)
        self.lines = 0

    def write(self, record: dict[str, Any]) -> None:
        self._handle.write(json.dumps(record, separators=(",", ":")) + "\n")
        self._handle.flush()
        self.lines += 1

    def finish(self) -> Path:
        """Sync and rename to the final name; returns it."""
        if not self._handle.closed:
            self._handle.flush()
            os.fsync(self._handle.fileno())
            self._handle.close()
        os.replace(self.partial, self.path)
        return self.path

    def abandon(self) -> Path:
        """Close without renaming: the records so far stay in ``OUT.partial`` (returned)."""
        if not self._handle.closed:
            self._handle.close()
        return self.partial

    def __enter__(self) -> LivePosesFile:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, traceback: TracebackType | None
    ) -> None:
        if kind is None:
            self.finish()
        else:
            self.abandon()
