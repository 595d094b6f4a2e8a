"""Points files (x,y,z,u,v CSV): round trip, line numbers in every error, and the synthetic sampler."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path

from patriot.errors import PatriotError
from patriot.geometry.calibration_points import (
    read_points_csv,
    sample_calibration_points,
    write_points_csv,
)
from patriot.geometry.camera import in_image, project_points


def test_round_trip_keeps_every_digit(tmp_path, rig, rng):
    points, pixels = sample_calibration_points(rig[0], rng, 25)
    path = tmp_path / "points.csv"
    write_points_csv(path, points, pixels)
    table = read_points_csv(path)
    np.testing.assert_array_equal(table.points_deck, points)
    np.testing.assert_array_equal(table.pixels, pixels)
    np.testing.assert_array_equal(table.lines, np.arange(2, 27))
    assert not list(tmp_path.glob(".*.tmp"))


def test_comments_blank_lines_extra_columns_and_any_column_order(tmp_path):
    path = tmp_path / "marks.csv"
    path.write_text(
        "\ufeff# deck marks, hand-picked\n"
        "label, v, u, z, y, x\n"
        "\n"
        "cat1 start, 600.5, 512.25, 0, 12, 301.5\n"
        "  # island corner\n"
        '"island, top", 88.5, 1610, 25, -23, 206\n'
    )
    table = read_points_csv(path)
    np.testing.assert_array_equal(table.points_deck, [[301.5, 12.0, 0.0], [206.0, -23.0, 25.0]])
    np.testing.assert_array_equal(table.pixels, [[512.25, 600.5], [1610.0, 88.5]])
    assert table.labels() == [f"{path}: line 4", f"{path}: line 6"]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "empty file"),
        ("# only a comment\n\n", "empty file"),
        ("x,y,z,u\n1,2,3,4\n", "line 1: header must name the columns x,y,z,u,v .missing v"),
        ("x,y,z,u,v,x\n", "line 1: column 'x' appears twice"),
        ("x,y,z,u,v\n", "no points"),
        ("x,y,z,u,v\n1,2,3,4,5\n1,2,3,4\n", "line 3: expected 5 fields, got 4"),
        ("x,y,z,u,v\n1,2,3,4,5\n\n1,2,three,4,5\n", "line 4: z is not a number .'three'."),
        ("x,y,z,u,v\n1,2,3,nan,5\n", "line 2: u is not a finite number"),
        ("x,y,z,u,v\n1,2,3,4,inf\n", "line 2: v is not a finite number"),
    ],
)
def test_malformed_files_name_the_line(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(PatriotError, match=message) as info:
        read_points_csv(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(PatriotError, match="no such file"):
        read_points_csv(tmp_path / "nope.csv")


@pytest.mark.parametrize("index", range(7))
def test_sampled_points_are_in_view_over_the_deck_and_not_coplanar(rig, deck, rng, index):
    camera = rig[index]
    points, pixels = sample_calibration_points(camera, rng, 30)
    projected, depth = project_points(camera, points)
    np.testing.assert_allclose(pixels, projected)
    assert np.all(in_image(camera, pixels, depth)) and np.all(depth >= 5.0)
    assert np.sum(points[:, 2] == 0.0) == 15
    assert np.all((points[:, 2] == 0.0) | ((points[:, 2] >= 2.0) & (points[:, 2] <= 25.0)))
    assert np.all(Path(deck.outline).contains_points(points[:, :2]))
