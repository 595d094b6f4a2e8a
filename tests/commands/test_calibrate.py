"""`patriot calibrate`: round trip through a CSV made from the default rig, and its errors."""

from __future__ import annotations

import numpy as np
import pytest

from patriot.cli import main
from patriot.geometry.calibration_points import sample_calibration_points, write_points_csv
from patriot.geometry.camera import load_cameras, save_cameras


def by_name(rig, name):
    return next(c for c in rig if c.name == name)


def assert_same_camera(estimate, truth, tolerance=1e-6):
    assert np.linalg.norm(estimate.K - truth.K) / np.linalg.norm(truth.K) < tolerance
    assert np.linalg.norm(estimate.R - truth.R) < tolerance
    assert np.linalg.norm(estimate.t - truth.t) / np.linalg.norm(truth.t) < tolerance
    assert np.abs(estimate.dist - truth.dist).max() < tolerance


def test_round_trip_from_a_csv_of_the_default_rig(tmp_path, rig, rng, capsys):
    camera = by_name(rig, "pano_3")
    points, pixels = sample_calibration_points(camera, rng, 30)
    csv_path, out = tmp_path / "pano_3.csv", tmp_path / "cal" / "pano_3.json"
    write_points_csv(csv_path, points, pixels)
    assert main(["calibrate", str(csv_path), "--out", str(out)]) == 0
    (calibrated,) = load_cameras(out)
    assert calibrated.name == "pano_3" and (calibrated.width, calibrated.height) == (1920, 1080)
    assert_same_camera(calibrated, camera)
    printed = capsys.readouterr().out
    assert "from 30 of 30 points: RMS 0.000 px" in printed and "rejected no points" in printed
    x, y, z = camera.center
    assert f"x {x:.3f} m, y {y:.3f} m, z {z:.3f} m" in printed


def test_rejected_rows_are_named_by_line(tmp_path, rig, rng, capsys):
    camera = by_name(rig, "fixed_aft")
    points, pixels = sample_calibration_points(camera, rng, 30)
    pixels[[4, 17]] += [[70.0, 0.0], [0.0, -60.0]]
    pixels = np.clip(pixels, 0.0, [1919.0, 1079.0])
    csv_path, out = tmp_path / "aft.csv", tmp_path / "aft.json"
    write_points_csv(csv_path, points, pixels)
    assert main(["calibrate", str(csv_path), "--out", str(out), "--name", "fixed_aft"]) == 0
    printed = capsys.readouterr().out
    assert "from 28 of 30 points" in printed
    assert "rejected 2 points off by more than 5 px: line 6 (" in printed and ", line 19 (" in printed
    assert_same_camera(load_cameras(out)[0], camera)


def run_failing(argv, capsys) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("patriot calibrate: error: ")
    return lines[0]


def test_a_bad_csv_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys):
    csv_path, out = tmp_path / "bad.csv", tmp_path / "out.json"
    csv_path.write_text("x,y,z,u,v\n1,2,3,4,5\n1,2,3,four,5\n")
    message = run_failing(["calibrate", str(csv_path), "--out", str(out)], capsys)
    assert "bad.csv: line 3: u is not a number" in message
    assert list(tmp_path.iterdir()) == [csv_path]


def test_coplanar_points_need_intrinsics(tmp_path, rig, rng, capsys):
    camera = by_name(rig, "pano_5")
    points, pixels = sample_calibration_points(camera, rng, 10, elevated_fraction=0.0)
    csv_path, out = tmp_path / "deck.csv", tmp_path / "cam.json"
    write_points_csv(csv_path, points, pixels)
    assert "coplanar" in run_failing(["calibrate", str(csv_path), "--out", str(out)], capsys)
    assert not out.exists()

    intrinsics = tmp_path / "lab.json"
    save_cameras(intrinsics, [camera])
    assert main(["calibrate", str(csv_path), "--out", str(out), "--intrinsics", str(intrinsics)]) == 0
    (calibrated,) = load_cameras(out)
    assert calibrated.name == "pano_5"
    assert_same_camera(calibrated, camera)
    assert "refined: rotation translation" in capsys.readouterr().out


def test_intrinsics_options_are_checked(tmp_path, rig, rng, capsys):
    points, pixels = sample_calibration_points(rig[0], rng, 10, elevated_fraction=0.0)
    csv_path, out, several = tmp_path / "deck.csv", tmp_path / "cam.json", tmp_path / "rig.json"
    write_points_csv(csv_path, points, pixels)
    save_cameras(several, rig)
    base = ["calibrate", str(csv_path), "--out", str(out), "--intrinsics", str(several)]
    assert "holds 7 cameras" in run_failing(base, capsys)
    assert "--width 1280 contradicts" in run_failing([*base, "--name", "pano_1", "--width", "1280"], capsys)
    assert "intrinsics" in run_failing([*base, "--name", "pano_1", "--distortion", "2"], capsys)
    assert main([*base, "--name", "pano_1"]) == 0
    assert_same_camera(load_cameras(out)[0], rig[0])


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--width", "1280", "--height", "720"], "outside the 1280x720 image"),
        (["--ransac-threshold", "-1"], "threshold"),
    ],
)
def test_bad_options(tmp_path, rig, rng, capsys, options, message):
    points, pixels = sample_calibration_points(by_name(rig, "pano_3"), rng, 30)
    csv_path = tmp_path / "p.csv"
    write_points_csv(csv_path, points, pixels)
    out = tmp_path / "o.json"
    assert message in run_failing(["calibrate", str(csv_path), "--out", str(out), *options], capsys)
    assert not out.exists()
