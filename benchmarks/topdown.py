"""Benchmark of the top-down pipelines (``hrnet``, ``encdec``) with their weights: median time per
camera frame of each stage (detector, keypoints / yaw network, solver + fusion) on a rendered clip,
with the detector run over all cameras of a time step in one batch and one camera at a time.

Each time step goes through the pipeline and the run's default tracker as ``patriot track`` runs it
(:func:`patriot.pipelines.runner.process_step`: the tracks' predictions are the outline
refinement's priors; without them every aircraft would get a new aircraft's search every step).
Times come from the pipelines' own stage clocks (``FrameEstimate.stage_seconds``) over the first
``--frames`` time steps (after one warm-up step), divided by the cameras per time step. Prints JSON
and writes it atomically to ``--out``. Not run in CI (it needs trained weights and minutes).

    .venv/bin/python benchmarks/topdown.py --data runs/demo/render --frames 20 --threads 2

``--runtime`` picks torch or ONNX Runtime (benchmarks/runtime.py compares the two in one run).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import torch
from tqdm import tqdm

from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from patriot.io import write_json
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import default_tracker, load_images, process_step
from patriot.runtime import DEFAULT_RUNTIME, RUNTIMES


def time_pipeline(
    dataset: RenderedDataset, name: str, frames: int, batch_cameras: bool, **options: object
) -> dict[str, float]:
    """Median seconds per camera frame of each stage, and of their sum, over ``frames`` time steps."""
    pipeline = build_pipeline(name, batch_cameras=batch_cameras, **options)
    steps = dataset.frames()[: frames + 1]
    per_stage: dict[str, list[float]] = {}
    label = f"{name} ({'batched' if batch_cameras else 'one camera at a time'})"
    tracker = default_tracker(pipeline)
    for index, frame_set in enumerate(tqdm(steps, desc=label, unit="step")):
        images = load_images(frame_set.image_paths)
        estimate = process_step(frame_set, dataset.camera_by_name, pipeline, tracker, images).estimate
        if index == 0:
            continue  # warm-up: oneDNN primitive creation
        cameras = len(images)
        for stage, seconds in estimate.stage_seconds.items():
            per_stage.setdefault(stage, []).append(seconds / cameras)
        per_stage.setdefault("total", []).append(sum(estimate.stage_seconds.values()) / cameras)
    return {stage: round(statistics.median(values), 5) for stage, values in per_stage.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, default=Path("runs/demo/render"), help="a rendered clip")
    parser.add_argument("--frames", type=int, default=20, help="time steps timed (default 20)")
    parser.add_argument("--pipelines", default="hrnet,encdec", help="comma-separated (default hrnet,encdec)")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    parser.add_argument("--device", default="cpu", help="cpu (default) or cuda")
    parser.add_argument(
        "--runtime", choices=RUNTIMES, default=DEFAULT_RUNTIME, help=f"default: {DEFAULT_RUNTIME}"
    )
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/topdown.json"))
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        dataset = RenderedDataset(args.data)
        results: dict[str, object] = {
            "data": str(args.data),
            "time_steps": args.frames,
            "cameras": len(dataset.cameras),
            "threads": args.threads,
            "device": args.device,
            "runtime": args.runtime,
            "unit": "seconds per camera frame (median)",
        }
        for name in [p.strip() for p in args.pipelines.split(",") if p.strip()]:
            options = {"device": args.device, "runtime": args.runtime}
            batched = time_pipeline(dataset, name, args.frames, True, **options)
            single = time_pipeline(dataset, name, args.frames, False, **options)
            results[name] = {
                "batched_cameras": batched,
                "one_camera_at_a_time": single,
                "detector_batching_speedup": round(single["detector"] / batched["detector"], 3),
            }
    except PatriotError as error:
        print(f"benchmarks/topdown.py: {error}", file=sys.stderr)
        return 2
    print(json.dumps(results, indent=2))
    write_json(args.out, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
