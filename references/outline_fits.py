"""Every outline fit and every refined pose of one pipeline's run, against the renderer's truth.

Runs ``pipeline`` (outline on) over a rendered dataset as ``patriot eval`` does and records:
- each fit ``fit_outline`` returns (its start, edge points found, inlier fraction, points within
  1 px, and its distance / heading error to the nearest true aircraft), tallied by inlier fraction
  and inliers: which fits are right (within 0.3 m and 0.6°) where;
- each pose the outline stage refines (its time, the fits tried, whether it was refined, whether a
  prediction was near), the costliest printed.

On the built-in scenario it tallies hrnet's 609 and encdec's 2200 fits (those with 30-40 % of the
outline and >= 350 points within 1 px were right: ``OutlineConfig.min_supported_*``), and the
outline time spent on poses 5-12 m from any aircraft.

    .venv/bin/python references/outline_fits.py runs/demo/render hrnet --out runs/outline_fits_hrnet.json
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

from patriot.data.rendered import RenderedDataset
from patriot.evaluation.experiment import aircraft_truth
from patriot.pipelines import outline
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import run_pipeline
from patriot.records import wrap_deg

RIGHT_M, RIGHT_DEG = 0.3, 0.6
FRACTIONS = [(0.0, 0.2), (0.2, 0.3), (0.3, 0.35), (0.35, 0.4), (0.4, 0.5), (0.5, 1.01)]
INLIERS = [(0, 150), (150, 250), (250, 350), (350, 450), (450, 10**6)]


def record_run(dataset_dir: Path, pipeline_name: str) -> tuple[list[dict], list[dict]]:
    """(fits, refined poses) of one run, each a dict (see the module doc)."""
    dataset = RenderedDataset(dataset_dir)
    truth = {record.frame: record for record in aircraft_truth(dataset)}
    fits: list[dict] = []
    poses: list[dict] = []
    frame = {"now": 0, "fits": 0}

    def nearest(x: float, y: float):
        return min(truth[frame["now"]].assets, key=lambda a: math.hypot(a.x - x, a.y - y))

    original_fit = outline.fit_outline
    original_starts = outline.OutlineRefiner._refine_from_starts

    def fit_outline(model, start, views, **options):
        fit = original_fit(model, start, views, **options)
        frame["fits"] += 1
        if fit is not None:
            true = nearest(fit.x, fit.y)
            fits.append(
                {
                    "frame": frame["now"],
                    "asset": true.id,
                    "points": fit.points,
                    "fraction": fit.inlier_fraction,
                    "inliers": fit.inliers,
                    "error_m": math.hypot(true.x - fit.x, true.y - fit.y),
                    "error_deg": wrap_deg(math.degrees(fit.yaw) - true.yaw_deg),
                }
            )
        return fit

    def refine_from_starts(self, pose, views, prior, **options):
        frame["fits"] = 0
        start = time.perf_counter()
        result = original_starts(self, pose, views, prior, **options)
        true = nearest(pose.x, pose.y)
        poses.append(
            {
                "frame": frame["now"],
                "asset": true.id,
                "from_truth_m": math.hypot(true.x - pose.x, true.y - pose.y),
                "seconds": time.perf_counter() - start,
                "fits": frame["fits"],
                "refined": "outline_px" in result.extra,
                "prior": prior is not None,
            }
        )
        return result

    outline.fit_outline = fit_outline
    outline.OutlineRefiner._refine_from_starts = refine_from_starts
    try:
        pipeline = build_pipeline(pipeline_name, solver="deck", outline=True)
        process = pipeline.process

        def process_frame(frame_set, *args, **kwargs):
            frame["now"] = frame_set.frame
            return process(frame_set, *args, **kwargs)

        pipeline.process = process_frame
        run_pipeline(dataset, pipeline)
    finally:
        outline.fit_outline = original_fit
        outline.OutlineRefiner._refine_from_starts = original_starts
    return fits, poses


def print_tallies(fits: list[dict], poses: list[dict]) -> None:
    right = [f["error_m"] < RIGHT_M and abs(f["error_deg"]) < RIGHT_DEG for f in fits]
    print(f"{len(fits)} fits, {sum(right)} right (within {RIGHT_M} m and {RIGHT_DEG}°)")
    for low, high in FRACTIONS:
        for few, many in INLIERS:
            chosen = [
                ok
                for f, ok in zip(fits, right, strict=True)
                if f["points"] >= 60 and low <= f["fraction"] < high and few <= f["inliers"] < many
            ]
            if chosen:
                print(
                    f"fraction [{low:.2f}, {high:.2f}) inliers [{few}, {many}): {len(chosen):5d} fits, "
                    f"{sum(chosen):5d} right ({100 * sum(chosen) / len(chosen):.0f} %)"
                )
    total = sum(p["seconds"] for p in poses)
    far = sum(p["seconds"] for p in poses if p["from_truth_m"] > 2.5)
    print(
        f"outline time {total:.0f} s over {len(poses)} poses; {far:.0f} s on poses > 2.5 m from any aircraft"
    )
    for p in sorted(poses, key=lambda p: -p["seconds"])[:15]:
        print(
            f"  frame {p['frame']:3d} {p['asset']} {p['from_truth_m']:5.2f} m off: {p['seconds']:5.1f} s, "
            f"{p['fits']} fits, refined {p['refined']}, prediction {p['prior']}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("dataset", type=Path, help="a rendered dataset (patriot render)")
    parser.add_argument("pipeline", help="hrnet or encdec (or another image pipeline)")
    parser.add_argument("--out", type=Path, help="write the fits and poses as JSON here")
    args = parser.parse_args()
    fits, poses = record_run(args.dataset, args.pipeline)
    if args.out:
        args.out.write_text(json.dumps({"fits": fits, "poses": poses}))
    print_tallies(fits, poses)


if __name__ == "__main__":
    main()
