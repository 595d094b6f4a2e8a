"""Benchmark of the two runtimes (``torch``, ``onnx``: :mod:`patriot.runtime`) on the ``hrnet``
pipeline with the outline stage: median milliseconds per camera frame of each stage (detector,
keypoints, solver+fusion, outline) and of their sum, the torch / onnx ratio of each, and how far
apart the two runtimes' poses are; beside them ``onnx_live``, ONNX Runtime with `patriot live`'s
settings (the detector on 2 of the cameras a step in turn, the others cropped at a tracker's
predictions without a second keypoint pass: it runs with a tracker, the others without).

Both pipelines run in the same process on the same time steps, alternating step by step (torch,
then onnx), so that load from other jobs on the machine falls on both alike. The first time step
is a warm-up (oneDNN primitive creation; the ONNX models' export to the cache on first use) and
is not timed. Poses are paired per class by nearest position; the JSON gives the largest position
(mm) and yaw (°) gap, and each runtime's share of true aircraft within 1 m and 0.5° (no tracker:
single-step poses), and the same for the per-camera solver poses (before fusion and outline).
Then the ONNX models of the last time step's inputs under each ONNX Runtime graph optimisation
level and thread count (``--sweep-repeats``), and with ``--proposals`` the torch detector with
fewer region proposals: its time and the camera frames whose detections change. Prints JSON and writes it atomically to ``--out``. Not run in CI.

    patriot render two-aircraft-occlusion --out runs/render-full --scale 1.0 --max-frames 6
    .venv/bin/python benchmarks/runtime.py --data runs/render-full --frames 4 --threads 2 --proposals 150,100
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from patriot.commands.live import DEFAULT_DETECTOR_CAMERAS
from patriot.data.crops import fit_size, image_to_tensor_layout, resize_image
from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from patriot.io import write_json
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import default_tracker, load_images, process_step
from patriot.pipelines.topdown import DetectorStage, crop_detections
from patriot.records import DeckPose, wrap_deg
from patriot.runtime import RUNTIMES
from patriot.runtime.session import providers, session_options

LIVE = "onnx_live"  # the onnx runtime with patriot live's settings (detector rotation, tracker crops)


def _yaw_gap(a: float | None, b: float | None) -> float:
    if a is None or b is None:
        return 0.0
    return abs(wrap_deg(a - b))


def pose_gaps(ours: list[DeckPose], theirs: list[DeckPose]) -> list[tuple[float, float]]:
    """(metres, degrees) from each of ``ours`` to the nearest of ``theirs`` of its class (inf if none)."""
    gaps = []
    for pose in ours:
        same = [p for p in theirs if p.class_name == pose.class_name]
        if not same:
            gaps.append((math.inf, math.inf))
            continue
        near = min(same, key=lambda p: math.hypot(p.x - pose.x, p.y - pose.y))
        gaps.append((math.hypot(near.x - pose.x, near.y - pose.y), _yaw_gap(near.yaw_deg, pose.yaw_deg)))
    return gaps


def session_sweep(model_path: Path, inputs: np.ndarray, repeats: int) -> dict[str, float]:
    """Median milliseconds per run of one ONNX model on ``inputs`` under each graph optimisation
    level × intra-op thread count (one inter-op thread, sequential execution)."""
    import onnxruntime

    levels = {
        "disabled": onnxruntime.GraphOptimizationLevel.ORT_DISABLE_ALL,
        "basic": onnxruntime.GraphOptimizationLevel.ORT_ENABLE_BASIC,
        "extended": onnxruntime.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
        "all": onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL,
    }
    out = {}
    for threads in (1, 2):
        for name, level in levels.items():
            options = session_options(threads)
            options.graph_optimization_level = level
            session = onnxruntime.InferenceSession(
                str(model_path), options, providers=["CPUExecutionProvider"]
            )
            feed = {session.get_inputs()[0].name: inputs}
            session.run(None, feed)
            times = []
            for _ in range(repeats):
                start = time.perf_counter()
                session.run(None, feed)
                times.append(time.perf_counter() - start)
            out[f"{name}, {threads} thread{'s' if threads > 1 else ''}"] = round(
                1000 * statistics.median(times), 1
            )
    return out


def proposal_sweep(dataset: RenderedDataset, counts: list[int]) -> dict[str, object]:
    """The torch detector with fewer region proposals than its checkpoint's: milliseconds per
    camera frame (median over every time step) and the camera frames whose detections (classes,
    count) change from the checkpoint's setting, or whose boxes move by more than 0.5 px."""
    stage = DetectorStage.load(None, torch.device("cpu"), "torch", share=False)
    steps = [load_images(frame_set.image_paths) for frame_set in dataset.frames()]

    def run(count: int) -> tuple[list[dict], float]:
        stage.model.rpn._post_nms_top_n["testing"] = count
        found, seconds = [], []
        for images in steps:
            start = time.perf_counter()
            found.append(stage(images))
            seconds.append((time.perf_counter() - start) / len(images))
        return found, 1000 * statistics.median(seconds)

    base, base_ms = run(stage.config.test_proposals)
    out: dict[str, object] = {f"{stage.config.test_proposals} (checkpoint)": {"ms": round(base_ms, 1)}}
    for count in counts:
        found, ms = run(count)
        changed = sum(
            len(a[camera]) != len(b[camera])
            or a[camera].class_names != b[camera].class_names
            or (len(a[camera]) > 0 and float(np.abs(a[camera].boxes - b[camera].boxes).max()) > 0.5)
            for a, b in zip(base, found, strict=True)
            for camera in a
        )
        out[str(count)] = {
            "ms": round(ms, 1),
            "camera_frames_changed": changed,
            "of": len(steps) * len(steps[0]),
        }
    stage.model.rpn._post_nms_top_n["testing"] = stage.config.test_proposals
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, default=Path("runs/render-full"), help="a 1920×1080 clip")
    parser.add_argument("--frames", type=int, default=5, help="time steps timed (default 5)")
    parser.add_argument("--threads", type=int, default=2, help="CPU threads of both runtimes (default 2)")
    parser.add_argument(
        "--sweep-repeats", type=int, default=3, help="runs per ONNX Runtime setting in the sweep (0: none)"
    )
    parser.add_argument(
        "--proposals",
        default="",
        help="comma-separated region-proposal counts to try on the torch detector (default: none)",
    )
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/runtime.json"))
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)  # ONNX Runtime's intra-op threads follow it
    try:
        dataset = RenderedDataset(args.data)
        steps = dataset.frames()[: args.frames + 1]
        pipelines = {
            name: build_pipeline("hrnet", runtime=name, device="cpu", outline=True) for name in RUNTIMES
        }
        # patriot live's settings: the detector on DEFAULT_DETECTOR_CAMERAS cameras a step in turn,
        # the rest cropped at the tracker's predictions without a second keypoint pass
        pipelines[LIVE] = build_pipeline(
            "hrnet",
            runtime="onnx",
            device="cpu",
            outline=True,
            detector_cameras=DEFAULT_DETECTOR_CAMERAS,
            refine_track_crops=False,
            share_detections=False,
        )
        live_tracker = default_tracker(pipelines[LIVE])
        variants = [*RUNTIMES, LIVE]
        per_stage: dict[str, dict[str, list[float]]] = {name: {} for name in variants}
        gaps: list[tuple[float, float]] = []
        solver_gaps: list[tuple[float, float]] = []  # the per-camera poses before fusion and outline
        in_spec: dict[str, list[bool]] = {name: [] for name in variants}
        for index, frame_set in enumerate(tqdm(steps, desc="hrnet torch vs onnx", unit="step")):
            images = load_images(frame_set.image_paths)
            estimates = {
                name: pipeline.process(frame_set, dataset.camera_by_name, images)
                for name, pipeline in pipelines.items()
                if name != LIVE
            }
            estimates[LIVE] = process_step(
                frame_set, dataset.camera_by_name, pipelines[LIVE], live_tracker, images
            ).estimate
            if index == 0:
                continue
            cameras = len(images)
            for name, estimate in estimates.items():
                stages = per_stage[name]
                for stage, seconds in estimate.stage_seconds.items():
                    stages.setdefault(stage, []).append(seconds / cameras)
                stages.setdefault("total", []).append(sum(estimate.stage_seconds.values()) / cameras)
                truth = [a for a in frame_set.truth.assets if a.class_name in {"fa18", "e2", "mh60"}]
                found = pose_gaps(truth, estimate.poses)
                in_spec[name].extend(d < 1.0 and y < 0.5 for d, y in found)
            gaps += pose_gaps(estimates["onnx"].poses, estimates["torch"].poses)
            gaps += pose_gaps(estimates["torch"].poses, estimates["onnx"].poses)
            solver_gaps += pose_gaps(estimates["onnx"].camera_poses, estimates["torch"].camera_poses)
        medians = {
            name: {stage: round(1000 * statistics.median(v), 2) for stage, v in stages.items()}
            for name, stages in per_stage.items()
        }
        results: dict[str, object] = {
            "data": str(args.data),
            "image_size": list(next(iter(images.values())).shape[1::-1]),
            "time_steps": len(steps) - 1,
            "cameras": len(dataset.cameras),
            "threads": args.threads,
            "onnxruntime_providers": providers(),
            "unit": "milliseconds per camera frame (median over time steps)",
            "torch": medians["torch"],
            "onnx": medians["onnx"],
            LIVE: medians[LIVE],
            "torch_over_onnx_live": {
                stage: round(medians["torch"][stage] / medians[LIVE][stage], 3)
                for stage in medians[LIVE]
                if medians[LIVE][stage] > 0 and stage in medians["torch"]
            },
            "torch_over_onnx": {
                stage: round(medians["torch"][stage] / medians["onnx"][stage], 3)
                for stage in medians["onnx"]
                if medians["onnx"][stage] > 0
            },
            "poses_compared": len(gaps),
            "max_position_gap_mm": round(1000 * max((g[0] for g in gaps), default=0.0), 3),
            "max_yaw_gap_deg": round(max((g[1] for g in gaps), default=0.0), 4),
            "camera_poses_compared": len(solver_gaps),
            "camera_poses_max_position_gap_mm": round(
                1000 * max((g[0] for g in solver_gaps), default=0.0), 3
            ),
            "camera_poses_max_yaw_gap_deg": round(max((g[1] for g in solver_gaps), default=0.0), 4),
            "in_spec_pct": {
                name: round(100 * float(np.mean(flags)), 1) if flags else None
                for name, flags in in_spec.items()
            },
        }
        if args.sweep_repeats > 0:
            onnx_pipeline = pipelines["onnx"]
            config = onnx_pipeline.detector.config
            first = next(iter(images.values()))  # the ONNX detector runs one frame at a time
            detector_inputs = image_to_tensor_layout(
                resize_image(first, fit_size(*first.shape[1::-1], config.min_size, config.max_size))[0]
            )[None]
            crops = crop_detections(
                images, onnx_pipeline.detector(images), onnx_pipeline.config.input_size, onnx_pipeline.padding
            )
            crop_inputs = np.stack([image_to_tensor_layout(crop.pixels) for crop in crops])
            results["onnxruntime_settings_ms_per_run"] = {
                f"detector ({len(detector_inputs)} frames)": session_sweep(
                    onnx_pipeline.detector.model.model.path, detector_inputs, args.sweep_repeats
                ),
                f"hrnet ({len(crop_inputs)} crops)": session_sweep(
                    onnx_pipeline.model.model.path, crop_inputs, args.sweep_repeats
                ),
            }
        counts = [int(c) for c in args.proposals.split(",") if c.strip()]
        if counts:
            results["detector_proposals"] = proposal_sweep(dataset, counts)
    except PatriotError as error:
        print(f"benchmarks/runtime.py: {error}", file=sys.stderr)
        return 2
    print(json.dumps(results, indent=2))
    write_json(args.out, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
