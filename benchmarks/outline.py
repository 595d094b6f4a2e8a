"""Benchmark of the outline refinement (``patriot.pipelines.outline``): its time per aircraft and per
aircraft-camera view on a rendered clip, and what it does to poses pushed off the truth.

Each of the first ``--frames`` time steps: every aircraft's true pose pushed by Gaussian noise
(``--push-m`` per axis, ``--push-deg`` in yaw, seeded), refined against the frame's images with
the other aircraft as occluders. Reports median milliseconds per aircraft and per view, and the
pushed and refined errors (median, p95, share within 1 m and 0.5°). Single-frame, no tracker:
the scenario's tracked numbers are `patriot eval --outline both`. Prints JSON and writes it
atomically to ``--out``. Not run in CI.

    .venv/bin/python benchmarks/outline.py --data runs/demo/render --frames 30

``--steps``: the whole time step instead, on each clip of ``--data`` (e.g. the built-in scenario
and the 33-aircraft deck of tests/data/crowded_deck.json, rendered with ``patriot render
tests/data/crowded_deck.json --out runs/crowded --scale 0.5``), with no tracker predictions (every
aircraft new: the most retries), once per case of :data:`STEP_CASES` in turns, ``--repeats``
times, so that other jobs' load falls on every case alike: the median step seconds, CPU seconds
per wall second (near 1: the fits hold the GIL), fits run, aircraft cut or left unrefined, the
refined poses' errors, and each case's time over the serial case's in the same run.

    .venv/bin/python benchmarks/outline.py --steps --data runs/demo/render runs/crowded --frames 2 \\
        --repeats 3 --out benchmarks/results/outline_steps.json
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
from patriot.pipelines.outline import OutlineConfig, OutlineRefiner
from patriot.pipelines.runner import load_images
from patriot.records import wrap_deg


def _errors(estimates, truth) -> list[tuple[float, float]]:
    return [
        (math.hypot(e.x - t.x, e.y - t.y), abs(wrap_deg(e.yaw_deg - t.yaw_deg)))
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


def step_cases(budget_s: float) -> dict[str, OutlineConfig]:
    """The step configurations timed by ``--steps``: one and two workers without a budget and with
    the default fit budget, and two workers with a ``budget_s`` wall-second budget alone."""
    fits = OutlineConfig().max_fits_per_step
    return {
        "serial": OutlineConfig(workers=1, max_fits_per_step=None),
        "threads2": OutlineConfig(workers=2, max_fits_per_step=None),
        f"serial_fits{fits}": OutlineConfig(workers=1),
        f"threads2_fits{fits}": OutlineConfig(workers=2),
        f"threads2_{budget_s:g}s": OutlineConfig(workers=2, max_fits_per_step=None, budget_s=budget_s),
    }


def _pushed(truth, rng, push_m: float, push_deg: float):
    return [
        replace(
            a,
            x=a.x + rng.normal(0, push_m),
            y=a.y + rng.normal(0, push_m),
            yaw_deg=a.yaw_deg + rng.normal(0, push_deg),
        )
        for a in truth
    ]


def time_steps(clip: Path, frames: int, repeats: int, cases: dict[str, OutlineConfig], args) -> dict:
    """The ``--steps`` numbers of one rendered clip (module doc)."""
    dataset = RenderedDataset(clip)
    aircraft = set(aircraft_classes())
    rng = np.random.default_rng(args.seed)
    steps = []
    for frame_set in dataset.frames()[:frames]:
        truth = [a for a in frame_set.truth.assets if a.class_name in aircraft]
        if truth:
            pushed = _pushed(truth, rng, args.push_m, args.push_deg)
            steps.append((truth, pushed, load_images(frame_set.image_paths)))
    refiners = {name: OutlineRefiner(config) for name, config in cases.items()}
    truth, pushed, images = steps[0]
    refiners["serial"].refine(pushed[:1], images, dataset.camera_by_name)  # numba's kernel loads
    rows: dict[str, dict[str, list]] = {
        name: {"s": [], "cpu": [], "work": [], "errors": []} for name in cases
    }
    for _ in tqdm(range(repeats), desc=clip.name, unit="repeat"):
        for truth, pushed, images in steps:
            for name, refiner in refiners.items():
                wall, cpu = time.perf_counter(), time.process_time()
                result = refiner.refine(pushed, images, dataset.camera_by_name)
                row = rows[name]
                row["s"].append(time.perf_counter() - wall)
                row["cpu"].append(time.process_time() - cpu)
                row["work"].append(result.work)
                row["errors"] += _errors(result.poses, truth)
    serial_s = statistics.median(rows["serial"]["s"])
    out = {"data": str(clip), "time_steps": len(steps), "aircraft": [len(t) for t, _, _ in steps]}
    for name, row in rows.items():
        median_s = statistics.median(row["s"])
        out[name] = {
            "median_s": round(median_s, 3),
            "cpu_per_wall": round(sum(row["cpu"]) / sum(row["s"]), 2),
            "over_serial": round(median_s / serial_s, 3),
            "fits": statistics.median(w.fits for w in row["work"]),
            "cut": statistics.median(w.cut for w in row["work"]),
            "unrefined": statistics.median(w.unrefined for w in row["work"]),
            "refined": _summary(row["errors"]),
        }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--data", type=Path, nargs="+", default=[Path("runs/demo/render")], help="rendered clips"
    )
    parser.add_argument("--frames", type=int, default=30, help="time steps (default 30)")
    parser.add_argument(
        "--push-m", type=float, default=0.3, help="position noise σ per axis, m (default 0.3)"
    )
    parser.add_argument("--push-deg", type=float, default=1.5, help="yaw noise σ, degrees (default 1.5)")
    parser.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    parser.add_argument("--out", type=Path, default=None, help="default benchmarks/results/outline.json")
    parser.add_argument("--steps", action="store_true", help="time whole steps per case (module doc)")
    parser.add_argument("--repeats", type=int, default=3, help="--steps: rounds of all cases (default 3)")
    parser.add_argument(
        "--budget-s", type=float, default=1.0, help="--steps: the wall-second budget case (default 1)"
    )
    args = parser.parse_args(argv)
    if args.steps:
        cases = step_cases(args.budget_s)
        try:
            results = {
                "push": {"m": args.push_m, "deg": args.push_deg, "seed": args.seed},
                "repeats": args.repeats,
                "clips": [time_steps(clip, args.frames, args.repeats, cases, args) for clip in args.data],
            }
        except PatriotError as error:
            print(f"error: {error}", file=sys.stderr)
            return 1
        print(json.dumps(results, indent=2))
        write_json(args.out or Path("benchmarks/results/outline_steps.json"), results)
        return 0
    if len(args.data) != 1:
        parser.error("one --data clip without --steps")
    args.data = args.data[0]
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
            pushed = _pushed(truth, rng, args.push_m, args.push_deg)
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
            kept += sum(p.outline_px is not None for p in refined)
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
    write_json(args.out or Path("benchmarks/results/outline.json"), results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
