"""README.md is the product's front door: short, and its results table made from the committed
benchmark results (scripts/results_table.py), never typed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
MAX_README_BYTES = 12 * 1024


def test_readme_fits_the_front_door():
    assert README.stat().st_size <= MAX_README_BYTES


def test_readme_results_table_matches_the_committed_results():
    check = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "results_table.py"), "--check"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert check.returncode == 0, check.stderr
