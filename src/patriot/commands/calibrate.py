"""Calibrate one camera from known deck points seen in its image.

Input: POINTS.csv, a header naming the columns x,y,z,u,v and one row per known point: its deck
position x, y, z in metres (x to the bow, y to port, z up, origin at the round-down on the
centreline) and where the camera image shows it, u, v in pixels (u right, v down, (0, 0) the centre
of the top-left pixel). Blank lines and '#' comments are skipped; extra columns (e.g. a label) are
ignored. Use at least 6 points, 2 or more of them off the deck plane (catapult ends, elevator
corners, deck markings at z = 0 plus island corners, the mast, parked aircraft's fin tips above
it), spread over the image; 30 or more let the lens distortion be fitted well.

Output: CAMERA.json, a camera file (SPEC 3) holding the one calibrated camera, written atomically.
It prints the RMS and worst reprojection error in pixels, the rows (line numbers) it rejected as
mislabeled, and the camera centre on the deck as a sanity check.

Method: normalized (Hartley) DLT inside RANSAC, decomposed into K, R, t; then Levenberg-Marquardt of
fx, fy, cx, cy, the distortion terms the point count supports and the pose (skew fixed at 0).
Points off by more than --ransac-threshold pixels under the final camera are rejected.
Distortion terms (--distortion auto): fewer than 10 points none, 10-29 k1, 30-99 k1 k2, 100 or
more k1 k2 p1 p2; k3 only when asked for (--distortion 5), as it overfits with tens of points.
With --intrinsics (a camera file whose K and distortion are known, e.g. from a lab calibration)
only the pose is solved (cv2.solvePnPRansac, then LM), and the points may all lie on the deck.

Image size: --width/--height, default 1920x1080 (the size of the rig's cameras) or the size in the
--intrinsics file; a pixel outside the image is an error, which catches a wrong size.

Examples:
  python scripts/make_calibration_points.py --camera pano_3 --out pano_3.csv   # a synthetic file
  patriot calibrate pano_3.csv --out pano_3.json
  patriot calibrate deck_marks.csv --out fwd.json --intrinsics lab_fwd.json --ransac-threshold 3
"""

from __future__ import annotations

import argparse
from pathlib import Path

from patriot.errors import PatriotError
from patriot.geometry.calibration import DEFAULT_RANSAC_THRESHOLD_PX, DISTORTION_CHOICES, calibrate_camera
from patriot.geometry.calibration_points import read_points_csv
from patriot.geometry.camera import Camera, load_cameras, save_cameras
from patriot.outputs import check_output_file

HELP = "calibrate one camera from known deck points (x,y,z,u,v CSV) seen in its image"

DEFAULT_WIDTH, DEFAULT_HEIGHT = 1920, 1080


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("points", metavar="POINTS.csv", help="known points: header x,y,z,u,v, one row each")
    parser.add_argument(
        "--out", required=True, metavar="CAMERA.json", help="camera file to write (replaced if it exists)"
    )
    parser.add_argument(
        "--name", help="camera name (default: the --intrinsics camera's, else the CSV's stem)"
    )
    parser.add_argument("--width", type=int, help=f"image width in pixels (default {DEFAULT_WIDTH})")
    parser.add_argument("--height", type=int, help=f"image height in pixels (default {DEFAULT_HEIGHT})")
    parser.add_argument(
        "--intrinsics", metavar="FILE", help="camera file with known K and distortion: solve the pose only"
    )
    parser.add_argument(
        "--ransac-threshold",
        type=float,
        default=DEFAULT_RANSAC_THRESHOLD_PX,
        metavar="PX",
        help=f"reject points off by more than PX pixels (default {DEFAULT_RANSAC_THRESHOLD_PX:g})",
    )
    parser.add_argument(
        "--distortion",
        default="auto",
        choices=["auto", *map(str, DISTORTION_CHOICES)],
        help="distortion terms to fit: 0, 1 (k1), 2 (k1 k2), 4 (+p1 p2), 5 (+k3); default auto",
    )
    parser.add_argument("--seed", type=int, default=0, help="RANSAC random seed (default 0)")


def _known_intrinsics(path: str, name: str | None) -> Camera:
    cameras = load_cameras(path)
    if name is not None:
        named = [c for c in cameras if c.name == name]
        if named:
            return named[0]
    if len(cameras) == 1:
        return cameras[0]
    names = ", ".join(c.name for c in cameras)
    if name is not None:
        raise PatriotError(f"{path}: no camera named {name!r} (it holds {names})")
    raise PatriotError(f"{path}: holds {len(cameras)} cameras ({names}); pick one with --name")


def run(args: argparse.Namespace) -> int:
    check_output_file(args.out, inputs=[args.points, args.intrinsics])
    points = read_points_csv(args.points)
    intrinsics = _known_intrinsics(args.intrinsics, args.name) if args.intrinsics else None
    if intrinsics is not None:
        for option, given, known in (
            ("--width", args.width, intrinsics.width),
            ("--height", args.height, intrinsics.height),
        ):
            if given is not None and given != known:
                raise PatriotError(f"{option} {given} contradicts {args.intrinsics} ({option[2:]} {known})")
    name = args.name or (intrinsics.name if intrinsics is not None else Path(args.points).stem)
    result = calibrate_camera(
        points.points_deck,
        points.pixels,
        width=args.width or DEFAULT_WIDTH,
        height=args.height or DEFAULT_HEIGHT,
        name=name,
        intrinsics=intrinsics,
        ransac_threshold_px=args.ransac_threshold,
        distortion_terms=args.distortion if args.distortion == "auto" else int(args.distortion),
        labels=points.labels(),
        seed=args.seed,
    )
    camera = result.camera
    save_cameras(args.out, [camera])

    used = int(result.inliers.sum())
    print(
        f"calibrated {camera.name!r} ({camera.width}x{camera.height}) from {used} of {len(result.inliers)} "
        f"points: RMS {result.rms_px:.3f} px, worst {result.max_px:.3f} px "
        f"(line {points.lines[result.worst_index]})"
    )
    if len(result.rejected):
        rows = ", ".join(f"line {points.lines[i]} ({result.errors_px[i]:.1f} px)" for i in result.rejected)
        print(f"rejected {len(result.rejected)} points off by more than {args.ransac_threshold:g} px: {rows}")
    else:
        print("rejected no points")
    print(f"refined: {' '.join(result.refined)}")
    x, y, z = camera.center
    print(f"camera centre on the deck: x {x:.3f} m, y {y:.3f} m, z {z:.3f} m")
    print(f"wrote {args.out}")
    return 0
