"""The coverage file: written, read back to the same grids, and refused in one line when wrong."""

from __future__ import annotations

import json

import numpy as np
import pytest

from patriot.errors import PatriotError
from patriot.evaluation.coverage import rig_coverage, summarise
from patriot.evaluation.coverage_file import coverage_file, read_coverage_file, write_coverage_file


@pytest.fixture(scope="module")
def written(tmp_path_factory, rig, deck):
    coverage = rig_coverage(rig, deck, cell_m=3.0)
    path = tmp_path_factory.mktemp("file") / "coverage.json"
    write_coverage_file(
        path, coverage_file(coverage, summarise(coverage, deck), deck=deck.name, rig="island")
    )
    return coverage, path


def test_round_trip_keeps_the_grids(written):
    coverage, path = written
    record = read_coverage_file(path)
    grid = coverage.grid
    np.testing.assert_array_equal(record.count_array(), np.where(grid.on_deck, coverage.count, -1))
    best = np.array([[np.nan if p is None else p for p in row] for row in record.pixels_broadside])
    # written to 0.1 px
    np.testing.assert_allclose(best, coverage.best("pixels_broadside"), atol=0.05, equal_nan=True)
    cameras = np.array([[-1 if c is None else c for c in row] for row in record.best_camera])
    np.testing.assert_array_equal(cameras, coverage.best_camera)
    for index, camera in enumerate(coverage.cameras):
        bit = np.array([[0 if b is None else (b >> index) & 1 for b in row] for row in record.seen_by])
        np.testing.assert_array_equal(bit.astype(bool), camera.sees)


def test_each_grid_row_is_one_line(written):
    coverage, path = written
    lines = path.read_text().splitlines()
    ny, nx = coverage.grid.shape
    for name in ("count", "seen_by", "best_camera", "pixels_broadside", "pixels_end_on"):
        start = lines.index(f'"{name}": [') + 1
        rows = [json.loads(line.rstrip(",")) for line in lines[start : start + ny]]
        assert [len(row) for row in rows] == [nx] * ny and lines[start + ny].startswith("]")
    assert json.loads(path.read_text())["grid"] == {"cell_m": 3.0, "x0": 0.0, "y0": -32.0, "nx": nx, "ny": ny}


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (lambda d: d.update(format="something-else"), ["format"]),
        (lambda d: d["count"].pop(), ["count", "rows"]),
        (lambda d: d["grid"].update(cell_m=-1), ["grid.cell_m"]),
        (lambda d: d.update(extra=1), ["extra"]),
    ],
)
def test_a_bad_file_is_one_line(written, tmp_path, change, words):
    _, path = written
    data = json.loads(path.read_text())
    change(data)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(PatriotError) as info:
        read_coverage_file(bad)
    message = str(info.value)
    assert "\n" not in message and "not a coverage file" in message
    for word in words:
        assert word in message
