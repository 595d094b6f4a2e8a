"""The people detector on torch and on ONNX Runtime: seconds per time step and whether the two give
the same boxes, on a rendered clip's frames as ``patriot live`` hands them to the stage (the
detector's ``--detector-cameras`` cameras of each time step in one batch, in turn over the rig).

Both stages (:func:`patriot.pipelines.people_stage.load_people_stage` with ``runtime="torch"`` and
``"onnx"``, the shipped ``people.pt`` at its own score threshold) run on the same time steps, one
after the other within each step, so that load on a shared machine falls on both alike; the first
step is a warm-up (and makes the ONNX export) and is not timed. Reported: each runtime's median
seconds per step, the ratio ONNX / torch of the medians, and the agreement of their boxes: the
number of boxes each found and the largest corner distance (frame px) between a torch box and
the ONNX box nearest to it.

Prints JSON and writes it atomically to ``--out`` with the machine's load average. Not run in CI.

    patriot render two-aircraft-occlusion --out /tmp/b540 --scale 0.5 --max-frames 30
    PYTHONPATH=src .venv/bin/python benchmarks/people_runtime.py --data /tmp/b540 \\
        --out benchmarks/results/people_runtime.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from patriot.commands.live import DEFAULT_DETECTOR_CAMERAS
from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from patriot.io import write_json
from patriot.pipelines.people_stage import PeopleStage, load_people_stage
from patriot.pipelines.runner import load_images
from patriot.records import Detections


def nearest_corner_distance(theirs: Detections, ours: Detections) -> float:
    """The largest, over ``theirs``' boxes, corner distance (px) to the nearest of ``ours``; inf
    when one side has a box and the other none, 0 when neither has any."""
    if len(theirs.boxes) == 0 or len(ours.boxes) == 0:
        return 0.0 if len(theirs.boxes) == len(ours.boxes) else float("inf")
    distance = np.abs(theirs.boxes[:, None, :] - ours.boxes[None, :, :]).max(axis=2)
    return float(distance.min(axis=1).max())


def timed(stage: PeopleStage, images: dict[str, np.ndarray]) -> tuple[dict[str, Detections], float]:
    start = time.perf_counter()
    found = stage(images)
    return found, time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, required=True, help="a rendered dataset (patriot render)")
    parser.add_argument("--steps", type=int, default=12, help="time steps timed after the warm-up")
    parser.add_argument("--detector-cameras", type=int, default=DEFAULT_DETECTOR_CAMERAS)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    try:
        dataset = RenderedDataset(args.data)
    except PatriotError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    frame_sets = dataset.frames()[: args.steps + 1]
    if len(frame_sets) < 2:
        print(f"error: {args.data} has {len(frame_sets)} time steps; need 2 or more", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="people-runtime-onnx-") as cache:
        os.environ["PATRIOT_ONNX_CACHE"] = cache  # the export is part of the warm-up, not reused
        stages = {
            runtime: load_people_stage(None, torch.device("cpu"), runtime=runtime)
            for runtime in ("torch", "onnx")
        }
        if stages["torch"] is None:
            print("error: no people.pt in the weights directory", file=sys.stderr)
            return 2
        seconds: dict[str, list[float]] = {"torch": [], "onnx": []}
        counts = {"torch": 0, "onnx": 0}
        worst_px = 0.0
        for index, frame_set in enumerate(frame_sets):
            images = load_images(frame_set.image_paths)
            names = sorted(images)
            start = (index * args.detector_cameras) % len(names)
            chosen = [names[(start + k) % len(names)] for k in range(min(args.detector_cameras, len(names)))]
            subset = {name: images[name] for name in chosen}
            found = {}
            for runtime, stage in stages.items():
                found[runtime], took = timed(stage, subset)
                if index > 0:
                    seconds[runtime].append(took)
                    counts[runtime] += sum(len(d.boxes) for d in found[runtime].values())
            if index > 0:
                for name in chosen:
                    worst_px = max(
                        worst_px,
                        nearest_corner_distance(found["torch"][name], found["onnx"][name]),
                        nearest_corner_distance(found["onnx"][name], found["torch"][name]),
                    )
    median = {runtime: statistics.median(values) for runtime, values in seconds.items()}
    image = load_images(frame_sets[0].image_paths)
    first = next(iter(image.values()))
    result = {
        "data": str(args.data),
        "resolution": f"{first.shape[1]}x{first.shape[0]}",
        "weights": stages["torch"].weights,
        "score_threshold": stages["torch"].score_threshold,
        "cameras_per_step": args.detector_cameras,
        "steps_timed": len(seconds["torch"]),
        "threads": args.threads,
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "seconds_per_step_median": {runtime: round(value, 4) for runtime, value in median.items()},
        "onnx_over_torch": round(median["onnx"] / median["torch"], 3),
        "boxes": counts,
        "largest_corner_distance_px": round(worst_px, 4),
    }
    print(json.dumps(result, indent=2))
    write_json(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
