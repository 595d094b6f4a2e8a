"""Benchmark of the outline refinement (``patriot.pipelines.outline``): its time per aircraft and per
aircraft-camera view on a rendered clip, and what it does to poses pushed off the truth.

Each of the first ``--frames`` time steps: every aircraft's true pose pushed by Gaussian noise
(``--push-m`` per axis, ``--push-deg`` in yaw, seeded), refined against the frame's images with
the other aircraft as occluders. Reports median milliseconds per aircraft and per view, and the
pushed and refined errors (median, p95, share within 1 m and 0.5°). Single-frame, no tracker:
the scenario's tracked numbers are `patriot eval --outline both`. Prints JSON and writes it
atomically to ``--out``. Not run in CI.

    .venv/bin/python benchmarks/outline.py --data runs/demo/render --frames 30
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from patriot.assets import aircraft_classes
from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from patriot.io import write_json
from patriot.pipelines.outline import OutlineRefiner
from patriot.pipelines.runner import load_images


def _errors(estimates, truth) -> list[tuple[float, float]]:
    return [
        (math.hypot(e.x - t.x, e.y - t.y), abs((e.yaw_deg - t.yaw_deg + 180.0) % 360.0 - 180.0))
        for e, t in zip(estimates, truth, strict=True)
    ]


def _summary(errors: list[tuple[float, float]]) -> dict[str, float]:
    distance, yaw = np.array(errors).T
    return {
        "in_spec_pct": round(float(np.mean((distance < 1.0) & (yaw < 0.5)) * 100), 1),
        "median_m": round(float(np.median(distance)), 4),
        "p95_m": round(float(np.percentile(distance, 95)), 4),
        "median_deg": round(float(np.median(yaw)), 3),
        "p95_deg": round(float(np.percentile(yaw, 95)), 3),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, default=Path("runs/demo/render"), help="a rendered clip")
    parser.add_argument("--frames", type=int, default=30, help="time steps (default 30)")
    parser.add_argument(
        "--push-m", type=float, default=0.3, help="position noise σ per axis, m (default 0.3)"
    )
    parser.add_argument("--push-deg", type=float, default=1.5, help="yaw noise σ, degrees (default 1.5)")
    parser.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/outline.json"))
    args = parser.parse_args(argv)
    try:
        dataset = RenderedDataset(args.data)
        refiner = OutlineRefiner()
        rng = np.random.default_rng(args.seed)
        aircraft = set(aircraft_classes())
        per_aircraft, per_view, pushed_errors, refined_errors, kept = [], [], [], [], 0
        steps = dataset.frames()[: args.frames + 1]
        for index, frame_set in enumerate(tqdm(steps, desc="outline", unit="step")):
            truth = [a for a in frame_set.truth.assets if a.class_name in aircraft]
            if not truth:
                continue
            pushed = [
                replace(
                    a,
                    x=a.x + rng.normal(0, args.push_m),
                    y=a.y + rng.normal(0, args.push_m),
                    yaw_deg=a.yaw_deg + rng.normal(0, args.push_deg),
                )
                for a in truth
            ]
            images = load_images(frame_set.image_paths)
            start = time.perf_counter()
            refined = refiner(pushed, images, dataset.camera_by_name)
            seconds = time.perf_counter() - start
            if index == 0:
                continue  # warm-up: numba's compiled kernel loads
            views = sum(len(refiner.views_of(p, images, dataset.camera_by_name)) for p in pushed)
            per_aircraft.append(seconds / len(truth))
            per_view.append(seconds / max(views, 1))
            pushed_errors += _errors(pushed, truth)
            refined_errors += _errors(refined, truth)
            kept += sum("outline_px" in p.extra for p in refined)
        results = {
            "data": str(args.data),
            "time_steps": len(per_aircraft),
            "push": {"m": args.push_m, "deg": args.push_deg, "seed": args.seed},
            "ms_per_aircraft": round(statistics.median(per_aircraft) * 1000, 1),
            "ms_per_aircraft_view": round(statistics.median(per_view) * 1000, 1),
            "fits_kept_pct": round(100 * kept / len(refined_errors), 1),
            "pushed": _summary(pushed_errors),
            "refined": _summary(refined_errors),
        }
    except PatriotError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print(json.dumps(results, indent=2))
    write_json(args.out, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
