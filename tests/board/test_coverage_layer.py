"""`GET /api/coverage`: the counts, cameras, best camera and pixels of a coverage file, checked
against the file's own numbers; 404 without one; a bad file refused in one line at start."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from patriot.board.app import create_app
from patriot.board.coverage_layer import load_coverage_layer
from patriot.cli import main
from patriot.geometry.camera import save_cameras
from tests.board.conftest import TOKEN, BoardProcess


def _decoded(reply: dict, field: str, dtype: str) -> np.ndarray:
    grid = reply["grid"]
    values = np.frombuffer(base64.b64decode(reply[field]), dtype=dtype)
    return values.reshape(grid["ny"], grid["nx"]).astype(np.int64)


def _file_grid(data: dict, field: str, none: int) -> np.ndarray:
    return np.array([[none if v is None else v for v in row] for row in data[field]], dtype=float)


def _check_against_file(reply: dict, data: dict) -> None:
    """Every array of the reply equals the coverage file's own grid (the file read as plain JSON)."""
    assert reply["grid"] == data["grid"]
    assert reply["cameras"] == [c["name"] for c in data["cameras"]]
    assert reply["deck"] == data["deck"] and reply["aircraft"] == data["aircraft"]
    mask_type = {1: "<u1", 2: "<u2", 4: "<u4"}[reply["seen_by_bytes"]]
    np.testing.assert_array_equal(_decoded(reply, "count", "<u1"), _file_grid(data, "count", 255))
    np.testing.assert_array_equal(_decoded(reply, "seen_by", mask_type), _file_grid(data, "seen_by", 0))
    np.testing.assert_array_equal(_decoded(reply, "best_camera", "<u1"), _file_grid(data, "best_camera", 255))
    # the file keeps 0.1 px, the layer whole pixels: rounding moves a value by at most half a pixel
    pixels = _decoded(reply, "pixels_broadside", "<u2")
    np.testing.assert_allclose(pixels, _file_grid(data, "pixels_broadside", 0), atol=0.5 + 1e-9)


def test_the_layer_round_trips_the_files_numbers(coverage_path, service, deck):
    data = json.loads(coverage_path.read_text())
    app = create_app(service, TOKEN, coverage=load_coverage_layer(coverage_path, deck))
    with TestClient(app) as client:
        reply = client.get("/api/coverage", headers={"Accept-Encoding": "gzip"})
        plain = client.get("/api/coverage", headers={"Accept-Encoding": "identity"})
    assert reply.status_code == 200 and reply.headers["content-encoding"] == "gzip"
    assert "content-encoding" not in plain.headers and plain.json() == reply.json()
    body = reply.json()
    assert body["source"] == "file" and body["rig"] == "island" and body["seen_by_bytes"] == 1
    _check_against_file(body, data)
    counts = _decoded(body, "count", "<u1")
    assert {0, 1, 2} <= set(np.unique(counts).tolist())  # a grid that exercises the colours


def test_without_coverage_the_route_is_404_with_a_reason(client):
    reply = client.get("/api/coverage")
    assert reply.status_code == 404
    detail = reply.json()["detail"]
    assert "\n" not in detail and "--coverage" in detail and "--cameras" in detail


def _bad(tmp_path: Path, source: Path, change) -> Path:
    data = json.loads(source.read_text())
    change(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return path


def _count_one_more(data: dict) -> None:
    """A cell's count one more than the cameras its seen_by bits name."""
    j, i = next((j, i) for j, row in enumerate(data["count"]) for i, v in enumerate(row) if v is not None)
    data["count"][j][i] += 1


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (None, ["no such file"]),
        ("not json", ["not valid JSON"]),
        (lambda d: d.pop("seen_by"), ["not a coverage file", "seen_by"]),
        (lambda d: d.update(deck="forrestal"), ["deck 'forrestal'", "'nimitz'"]),
        (_count_one_more, ["count and seen_by"]),
    ],
)
def test_a_bad_coverage_file_is_one_line_before_serving(tmp_path, coverage_path, capsys, change, words):
    if change is None:
        path = tmp_path / "missing.json"
    elif change == "not json":
        path = tmp_path / "bad.json"
        path.write_text("{ nope")
    else:
        path = _bad(tmp_path, coverage_path, change)
    db = tmp_path / "board.sqlite3"
    assert main(["board", "--db", str(db), "--port", "0", "--coverage", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("patriot board: error:") and str(path) in err
    for word in words:
        assert word in err
    assert not db.exists()  # refused before the event log was opened


def test_a_bad_camera_file_is_one_line_before_serving(tmp_path, capsys):
    cameras = tmp_path / "cameras.json"
    cameras.write_text('{"cameras": [{"name": "c1"}]}')
    db = tmp_path / "board.sqlite3"
    assert main(["board", "--db", str(db), "--port", "0", "--cameras", str(cameras)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(cameras) in err and not db.exists()


def test_the_board_computes_the_layer_from_a_camera_file_as_patriot_coverage_does(tmp_path, rig):
    cameras = tmp_path / "cameras.json"
    save_cameras(cameras, rig)
    out = tmp_path / "coverage"
    assert main(["coverage", str(cameras), "--out", str(out), "--quiet"]) == 0
    data = json.loads((out / "coverage.json").read_text())
    board = BoardProcess(tmp_path / "board.sqlite3", "--cameras", str(cameras))
    try:
        reply = httpx.get(board.url + "/api/coverage", timeout=10.0).json()
    finally:
        board.kill()
    assert reply["source"] == "cameras" and data["grid"]["cell_m"] == 1.0
    _check_against_file(reply, data)
