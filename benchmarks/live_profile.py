"""Where a `patriot live` time step's time goes: the ``hrnet`` pipeline with `patriot live`'s
settings (ONNX Runtime, the detector on 2 cameras a step in turn, the others cropped at the
tracker's predictions without a second keypoint pass, the outline within its 0.5 s budget, no
detection sharing) on a rendered clip's time steps, each step's frames decoded as a played
dataset's are (:class:`patriot.live.steps.LiveStep`, two decoding threads), then the tracker and
the record's JSON.

Each stage's function is wrapped in a wall clock for the run (nothing in the pipeline changes):
milliseconds per time step (median over the timed steps), each stage's share of the step's
wall time (summed over the timed steps) and its calls per step (crops: one call per crop). Nested stages are listed under their parent (``  ``).
The first time step is a warm-up and is not timed. The machine's load average goes with the
numbers: on a shared machine compare shares, or ratios within one run. Prints JSON and writes it
atomically to ``--out``. Not run in CI.

    patriot render two-aircraft-occlusion --out runs/render-full --scale 1.0 --max-frames 15
    .venv/bin/python benchmarks/live_profile.py --data runs/render-full --frames 8
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import statistics
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import cv2
import torch

import patriot.data.codecs as codecs
import patriot.models.detector as detector_module
import patriot.pipelines.hrnet as hrnet_module
import patriot.pipelines.outline as outline_module
import patriot.pipelines.people_stage as people_stage_module
import patriot.pipelines.solving as solving_module
import patriot.pipelines.topdown as topdown_module
import patriot.runtime.networks as networks
from patriot.commands.live import DEFAULT_DETECTOR_CAMERAS
from patriot.data.rendered import FrameSet, RenderedDataset
from patriot.errors import PatriotError
from patriot.io import write_json
from patriot.live.loop import LiveRecord
from patriot.live.readers import CameraFrame
from patriot.live.steps import LiveStep
from patriot.pipelines.outline import OutlineConfig
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import default_tracker, process_step

# (stage, module or class, attribute): the functions timed; a stage listed after another whose
# calls contain it is nested in it (its time is also in the parent's)
STAGES: list[tuple[str, object, str]] = [
    ("detector", topdown_module.DetectorStage, "__call__"),
    ("  detector: resize", detector_module, "resize_image"),
    ("  detector: colour + float layout", detector_module, "image_to_tensor_layout"),
    ("  detector: network", networks.OnnxDetector, "__call__"),
    ("  detector: people detector", people_stage_module.PeopleStage, "__call__"),
    ("crops (cv2.warpAffine)", topdown_module, "warp_crop"),
    ("crops → tensor", hrnet_module, "crops_tensor"),
    ("keypoint network + flip test", hrnet_module.HRNetPipeline, "_crop_keypoints"),
    ("  keypoint network", networks.OnnxNetwork, "__call__"),
    ("  heatmap decoding", codecs.HeatmapCodec, "decode"),
    ("solver + fusion", solving_module, "solve_keypoint_sets_reporting_failures"),
    ("outline refinement", solving_module, "refine_estimate_poses"),
    ("  outline: edge gradients", outline_module, "edge_gradients"),
    ("  outline: scale fits", outline_module.OutlineRefiner, "_with_scales"),
    ("ground assets", hrnet_module, "add_ground_assets"),
]


class StageClock:
    """Wall seconds and calls per stage, summed within a time step."""

    def __init__(self) -> None:
        self.step: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)

    def wrap(self, name: str, function: Callable) -> Callable:
        @functools.wraps(function)
        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                self.step[name] += time.perf_counter() - start
                self.calls[name] += 1

        return timed

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.step[name] += time.perf_counter() - start


def _live_step(frame_set: FrameSet) -> LiveStep:
    """The frame set's images as a played dataset's live step: decoded on first use."""

    def loader(path: Path):
        return lambda: cv2.imread(str(path), cv2.IMREAD_COLOR)

    frames = {
        name: CameraFrame(name, None, time.time(), frame_set.frame, loader(path))
        for name, path in sorted(frame_set.image_paths.items())
    }
    return LiveStep(frames, time.time(), 0.0, frame_set.frame, (), time.time())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, default=Path("runs/render-full"), help="a rendered clip")
    parser.add_argument("--frames", type=int, default=8, help="time steps timed (default 8)")
    parser.add_argument("--threads", type=int, default=2, help="CPU threads (default 2)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/live_profile.json"))
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)  # ONNX Runtime's intra-op threads follow it
    try:
        dataset = RenderedDataset(args.data)
        steps = dataset.frames()[: args.frames + 1]
        if len(steps) < 2:
            raise PatriotError(f"--data {args.data}: needs at least 2 time steps")
        pipeline = build_pipeline(
            "hrnet",
            runtime="onnx",
            device="cpu",
            outline=OutlineConfig(budget_s=0.5),
            detector_cameras=DEFAULT_DETECTOR_CAMERAS,
            refine_track_crops=False,
            share_detections=False,
        )
    except PatriotError as error:
        print(f"benchmarks/live_profile.py: {error}", file=sys.stderr)
        return 2
    tracker = default_tracker()
    clock = StageClock()
    saved = [(owner, attribute, getattr(owner, attribute)) for _, owner, attribute in STAGES]
    for (name, owner, attribute), (_, _, function) in zip(STAGES, saved, strict=True):
        setattr(owner, attribute, clock.wrap(name, function))
    per_step: list[dict[str, float]] = []
    load_start = os.getloadavg()
    try:
        for index, frame_set in enumerate(steps):
            clock.step = defaultdict(float)
            if index == 1:
                clock.calls = defaultdict(int)  # the timed steps' calls only
            start = time.perf_counter()
            live_step = _live_step(frame_set)
            with clock.stage("frame decoding (2 threads)"):
                images = live_step.images
            with clock.stage("pipeline"):
                result = process_step(
                    FrameSet(frame_set.frame, frame_set.t, {}, images=images),
                    dataset.camera_by_name,
                    pipeline,
                    tracker,
                    images,
                )
            with clock.stage("record → JSON"):
                record = LiveRecord(result.tracked, live_step.capture_t, 0.0, 0.0, 1.0, (), 0.0)
                json.dumps(record.to_json())
            clock.step["step"] = time.perf_counter() - start
            clock.step["tracker"] = result.timing["tracking"]
            if index > 0:
                per_step.append(dict(clock.step))
    finally:
        for owner, attribute, function in saved:
            setattr(owner, attribute, function)
    names = ["frame decoding (2 threads)", "pipeline", *(s[0] for s in STAGES), "tracker", "record → JSON"]
    wall = sum(step["step"] for step in per_step)
    results = {
        "data": str(args.data),
        "image_size": list(next(iter(images.values())).shape[1::-1]),
        "cameras": len(images),
        "time_steps": len(per_step),
        "threads": args.threads,
        "load_average_1min": [round(load_start[0], 2), round(os.getloadavg()[0], 2)],
        "ms_per_step": round(1000 * statistics.median(step["step"] for step in per_step), 1),
        "stages": {
            name: {
                "ms_per_step": round(1000 * statistics.median(step.get(name, 0.0) for step in per_step), 1),
                "share_pct": round(100 * sum(step.get(name, 0.0) for step in per_step) / wall, 1),
                **(
                    {"calls_per_step": round(clock.calls[name] / len(per_step), 2)}
                    if name in clock.calls
                    else {}
                ),
            }
            for name in names
        },
    }
    print(json.dumps(results, indent=2, ensure_ascii=False))
    write_json(args.out, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
