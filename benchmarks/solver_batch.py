"""Benchmark of the pose-solving stage: ``solve_keypoint_sets`` with scipy's per-problem deck solver
(``solve_deck_poses_scipy``, one ``least_squares`` per keypoint set and wing model) vs the batched
one (``solve_deck_poses``), in the same process, for 2, 10, 20 and 40 aircraft in view.

A scene puts N aircraft (F/A-18, E-2 or MH-60, wings spread or folded at random) at random poses on
the deck at least 12 m apart, projects their 17 keypoints into the island rig's cameras with 1 px
Gaussian noise (one keypoint moved 40–200 px in a fifth of the sets) and keeps, per aircraft, the
camera that sees the most keypoints; every fifth aircraft (at least one) is also kept in its second
camera, so the fused stage has joint multi-camera solves. Each path solves each scene ``--repeats``
times, alternating; the JSON gives per N the median time per call (ms), the scipy/batched ratio, the
per-camera stage split into its seeds (the same per-problem ``seed_deck_pose`` in both paths) and its
refinement from those seeds, and the largest pose difference between the paths. Writes
benchmarks/results/solver_batch.json atomically. Not run in CI.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/solver_batch.py --scenes 5 --repeats 5
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before NumPy starts its BLAS threads

import argparse
import json
import math
import statistics
import time
from pathlib import Path

import numpy as np

from patriot.assets import load_aircraft
from patriot.geometry.camera import Camera
from patriot.geometry.deck_pose import seed_deck_pose
from patriot.geometry.deck_pose_batch import DeckPoseProblem, solve_deck_poses, solve_deck_poses_scipy
from patriot.geometry.pose import KeypointObservation, ObservationRows, observe_keypoints
from patriot.geometry.rigs import load_rig
from patriot.io import write_json
from patriot.pipelines.solving import WINGS, solve_keypoint_sets
from patriot.records import Keypoints, wrap_deg

PATHS = {"scipy": solve_deck_poses_scipy, "batched": solve_deck_poses}


def random_scene(cameras: list[Camera], aircraft: int, rng: np.random.Generator) -> list[Keypoints]:
    """Keypoint sets of ``aircraft`` aircraft: one camera each, every fifth also a second camera."""
    sets: list[Keypoints] = []
    placed: list[tuple[float, float]] = []
    while len(placed) < aircraft:
        x, y = float(rng.uniform(40, 300)), float(rng.uniform(-25, 35))
        if any(math.hypot(x - u, y - v) < 12.0 for u, v in placed):
            continue
        class_name = str(rng.choice(["fa18", "e2", "mh60"]))
        model = load_aircraft(class_name).points(str(rng.choice(["spread", "folded"])))
        views = observe_keypoints(
            cameras, model, x, y, float(rng.uniform(-math.pi, math.pi)), noise_px=1.0, rng=rng, min_visible=8
        )
        if not views:
            continue  # under the island: no camera sees it
        views.sort(key=lambda o: -int(o.used.sum()))
        kept = views[: 2 if len(placed) % 5 == 0 and len(views) > 1 else 1]
        for view in kept:
            pixels = np.nan_to_num(view.pixels)
            if rng.random() < 0.2:
                wild = rng.choice(np.flatnonzero(view.used))
                angle = rng.uniform(0, 2 * math.pi)
                pixels[wild] += rng.uniform(40, 200) * np.array([math.cos(angle), math.sin(angle)])
            sets.append(Keypoints(view.camera.name, class_name, pixels, view.weights, f"AC{len(placed)}"))
        placed.append((x, y))
    return sets


def largest_difference(a, b) -> dict[str, float]:
    """Largest |Δx|, |Δy| (m) and |Δyaw| (deg) between two (fused, per-camera) answers."""
    if [len(poses) for poses in a] != [len(poses) for poses in b]:
        return {"pose_count_differs": 1.0}
    pairs = [(p, q) for mine, theirs in zip(a, b, strict=True) for p, q in zip(mine, theirs, strict=True)]
    return {
        "position_m": max(max(abs(p.x - q.x), abs(p.y - q.y)) for p, q in pairs),
        "yaw_deg": max(abs(wrap_deg(p.yaw_deg - q.yaw_deg)) for p, q in pairs),
    }


def per_camera_parts(sets: list[Keypoints], cameras: dict[str, Camera]) -> dict[str, float]:
    """ms of the per-camera stage's parts (every set × both wing models): the seeds (shared by both
    paths), then the refinement alone from those seeds (as ``init``), scipy vs batched."""
    problems = [
        DeckPoseProblem(
            [KeypointObservation.from_keypoints(k, cameras[k.camera])],
            load_aircraft(k.class_name).points(wings),
        )
        for k in sets
        for wings in WINGS
    ]
    start = time.perf_counter()
    seeds = [
        seed_deck_pose(p.observations, ObservationRows.stack(p.observations), p.model_points)
        for p in problems
    ]
    parts = {"seeds_ms": 1e3 * (time.perf_counter() - start)}
    seeded = [
        DeckPoseProblem(p.observations, p.model_points, tuple(s))
        for p, s in zip(problems, seeds, strict=True)
        if s is not None
    ]
    for name, solve_deck in PATHS.items():
        start = time.perf_counter()
        solve_deck(seeded)
        parts[f"refine_{name}_ms"] = 1e3 * (time.perf_counter() - start)
    return parts


def run(counts: list[int], scenes: int, repeats: int, seed: int) -> dict:
    rig = load_rig("island")
    cameras = {c.name: c for c in rig}
    rng = np.random.default_rng(seed)
    solve_keypoint_sets(random_scene(rig, 2, rng), cameras)  # warm-up (imports, caches)
    results: dict = {
        "function": "patriot.pipelines.solving.solve_keypoint_sets (solver='deck')",
        "paths": {"scipy": "solve_deck_poses_scipy", "batched": "solve_deck_poses"},
        "scenes": scenes,
        "repeats": repeats,
        "seed": seed,
        "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
        "note": (
            "2-core machine loaded by two model trainings while this ran: absolute times are "
            "pessimistic, the scipy/batched ratio is the point"
        ),
        "unit": "milliseconds per call (median over scenes x repeats)",
        "per_camera_stage": (
            "every keypoint set x both wing models alone: the closed-form seeds (seed_deck_pose per "
            "problem in both paths) and the refinement from them, scipy vs batched"
        ),
        "aircraft": {},
    }
    for count in counts:
        times: dict[str, list[float]] = {name: [] for name in PATHS}
        parts: dict[str, list[float]] = {}
        sets_per_scene, difference = [], {"position_m": 0.0, "yaw_deg": 0.0}
        for _ in range(scenes):
            sets = random_scene(rig, count, rng)
            sets_per_scene.append(len(sets))
            answers = {}
            for _ in range(repeats):
                for name, solve_deck in PATHS.items():
                    start = time.perf_counter()
                    answers[name] = solve_keypoint_sets(sets, cameras, solve_deck=solve_deck)
                    times[name].append(1e3 * (time.perf_counter() - start))
                for key, value in per_camera_parts(sets, cameras).items():
                    parts.setdefault(key, []).append(value)
            for key, value in largest_difference(answers["scipy"], answers["batched"]).items():
                difference[key] = max(difference.get(key, 0.0), value)
        medians = {name: statistics.median(values) for name, values in times.items()}
        stage = {key: round(statistics.median(values), 2) for key, values in parts.items()}
        stage["refine_speedup"] = round(stage["refine_scipy_ms"] / stage["refine_batched_ms"], 2)
        results["aircraft"][str(count)] = {
            "keypoint_sets_median": statistics.median(sets_per_scene),
            "scipy_ms": round(medians["scipy"], 2),
            "batched_ms": round(medians["batched"], 2),
            "speedup": round(medians["scipy"] / medians["batched"], 2),
            "per_camera_stage": stage,
            "largest_difference": {k: float(f"{v:.3g}") for k, v in difference.items()},
        }
        print(f"{count} aircraft: {results['aircraft'][str(count)]}", flush=True)
    return results


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--aircraft", type=int, nargs="+", default=[2, 10, 20, 40], help="aircraft per scene")
    parser.add_argument("--scenes", type=int, default=5, help="random scenes per aircraft count (5)")
    parser.add_argument("--repeats", type=int, default=5, help="timed calls per scene and path (5)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (0)")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path(__file__).parent / "results" / "solver_batch.json",
        help="JSON output",
    )
    args = parser.parse_args()
    results = run(args.aircraft, args.scenes, args.repeats, args.seed)
    write_json(args.out, results)
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
