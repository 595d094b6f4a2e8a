"""Benchmark of the people detector (:mod:`patriot.models.people`, the pipelines' person boxes
where ``people.pt`` is present) beside the Faster R-CNN detector's own person boxes: recall of the
deck crew against distance and box height, time per camera frame, and the ``hrnet`` pipeline's
people rows with each.

1. **Recall** on ``--recall-scenario`` rendered at full size (1920×1080), its first
   ``--recall-frames`` time steps, the ``--recall-cameras`` of its rig, matched as in
   ``benchmarks/people_tiles.py`` (one-to-one, SciPy's Hungarian assignment on torchvision's box
   IoU, IoU ≥ ``--iou``): the people detector at its own score threshold (the one its training
   chose on the validation data's best F1) and at ``DIAGNOSTIC_SCORE``, over a ladder of scores (a
   description, not a choice), per distance bin and box-height bin; the Faster R-CNN full-frame
   pass (``people_tiles.recall_study``) on the same frames for comparison.
2. **Seconds per camera frame**: the people stage's own clock (all cameras of a time step in one
   batch), median over the time steps after a warm-up one; the Faster R-CNN pass's likewise.
3. **People rows**: the ``hrnet`` pipeline (outline off) tracked over ``--eval-frames`` time steps
   of ``--eval-scenario`` (a validation scenario with crew) at full size, with and without the
   people detector, scored as ``patriot eval`` scores them
   (:func:`patriot.evaluation.ground_metrics.evaluate_ground`): % of time steps within 1 m, median
   error, ID switches, false people (ghosts) per time step.

Prints JSON and writes it atomically to ``--out`` with the machine's load average before and after.

    .venv/bin/python benchmarks/people_detector.py --threads 1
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
from people_tiles import (
    PIPELINE_SCORE,
    REPO,
    PersonRecall,
    recall_study,
    render,
)

from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from patriot.evaluation.ground_metrics import evaluate_ground, seen_in_boxes
from patriot.io import write_json
from patriot.pipelines.people_stage import PeopleStage, load_people_stage
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import load_images, run_pipeline

DIAGNOSTIC_SCORE = 0.05  # the people detector's decoding floor here (a description of misses)
SCORE_LADDER = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)


def people_recall(dataset: RenderedDataset, stage: PeopleStage, iou: float) -> dict[str, object]:
    """Recall per distance and height bin, unmatched boxes and seconds per camera frame of the
    people stage at its own threshold (and the diagnostic one)."""
    threshold = stage.score_threshold
    stage.score_threshold = DIAGNOSTIC_SCORE
    recall = PersonRecall(threshold, iou, SCORE_LADDER)
    seconds: list[float] = []
    for index, frame_set in enumerate(dataset.frames()):
        images = load_images(frame_set.image_paths)
        found_all = stage(images)
        if index > 0:  # the first step is a warm-up (oneDNN primitive creation)
            seconds.append(stage.last_seconds / len(images))
        for name in images:
            found = found_all[name]  # its person boxes (a detector with vehicle classes has more)
            found = found[np.array([c == "person" for c in found.class_names], dtype=bool)]
            recall.add(frame_set, dataset.camera_by_name[name], found.boxes, found.confidence)
    stage.score_threshold = threshold
    summary = recall.summary()
    summary.pop("matched_person_score_max")
    return {
        "detector": "people detector",
        "weights": os.path.relpath(stage.weights, REPO),
        "input": f"frame scaled to {stage.config.input_width} px wide, heatmap stride {stage.config.stride}",
        "score_threshold": threshold,
        **summary,
        "seconds_per_camera_frame": round(statistics.median(seconds), 4) if seconds else None,
    }


def people_rows(dataset: RenderedDataset, people_checkpoint: Path | None, device: str) -> dict[str, object]:
    """The ``person`` row for the ``hrnet`` pipeline with the people detector (a checkpoint) or
    without it (None: the Faster R-CNN's own person boxes)."""
    pipeline = build_pipeline(
        "hrnet",
        outline=False,
        device=device,
        share_detections=False,
        people_detector=people_checkpoint is not None,
        people_checkpoint=people_checkpoint,
    )
    start = time.perf_counter()
    run = run_pipeline(dataset, pipeline, progress=False)
    seconds = time.perf_counter() - start
    truth = sorted(dataset.truth.values(), key=lambda r: r.frame)
    rows = evaluate_ground(truth, run.tracked, seen=seen_in_boxes(dataset.frames()))
    person = rows.get("person")
    return {
        "person_boxes_from": "people detector" if people_checkpoint else "Faster R-CNN detector",
        "person": None if person is None else person.to_json(),
        "pipeline_seconds_per_time_step": round(seconds / len(dataset), 3),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--recall-scenario", type=Path, default=REPO / "benchmarks/scenarios/crew-noon.json")
    parser.add_argument(
        "--recall-frames", type=int, default=3, help="time steps (default 3; the first a warm-up)"
    )
    parser.add_argument("--recall-cameras", default="pano_1,pano_2,pano_4,fixed_fwd,fixed_aft")
    parser.add_argument(
        "--eval-scenario",
        type=Path,
        default=REPO / "src/patriot/synth/scenarios/validation/val_crew_tow_bow.json",
    )
    parser.add_argument("--eval-cameras", default="pano_1,pano_2,fixed_fwd")
    parser.add_argument(
        "--eval-frames",
        type=int,
        default=20,
        help="time steps tracked (default 20: the scenario's all; 0: none)",
    )
    parser.add_argument(
        "--people-checkpoint",
        type=Path,
        help="people detector weights (default: people.pt in the weights directory)",
    )
    parser.add_argument("--iou", type=float, default=0.3, help="IoU a detection needs (default 0.3)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks/results/people_detector.json")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        stage = load_people_stage(args.people_checkpoint, torch.device(args.device))
        if stage is None:
            raise PatriotError("no people.pt in the weights directory: pass --people-checkpoint")
        checkpoint = Path(stage.weights)
        load_before = os.getloadavg()
        results: dict[str, object] = {
            "machine": {"cpus": os.cpu_count(), "threads": args.threads, "device": args.device},
            "match": f"one-to-one, IoU >= {args.iou:g} with the truth person box (no centre-in-box fallback)",
            "faster_rcnn_score_threshold": PIPELINE_SCORE,
        }
        with tempfile.TemporaryDirectory() as scratch:
            recall_data = render(
                args.recall_scenario,
                Path(scratch) / "recall",
                args.recall_frames,
                args.recall_cameras.split(","),
            )
            results["recall"] = {
                "scenario": str(args.recall_scenario.resolve().relative_to(REPO)),
                "time_steps": len(recall_data),
                "cameras": sorted(recall_data.camera_by_name),
                "resolution": "1920x1080",
                "detectors": [
                    people_recall(recall_data, stage, args.iou),
                    {
                        "detector": "Faster R-CNN",
                        **recall_study(recall_data, None, args.iou, torch.device(args.device)),
                    },
                ],
            }
            if args.eval_frames > 0:
                eval_data = render(
                    args.eval_scenario, Path(scratch) / "eval", args.eval_frames, args.eval_cameras.split(",")
                )
                results["people_rows"] = {
                    "scenario": str(args.eval_scenario.resolve().relative_to(REPO)),
                    "time_steps": len(eval_data),
                    "cameras": sorted(eval_data.camera_by_name),
                    "resolution": "1920x1080",
                    "pipeline": "hrnet, outline off",
                    "runs": [
                        people_rows(eval_data, checkpoint, args.device),
                        people_rows(eval_data, None, args.device),
                    ],
                }
        results["machine"]["load_average_1min_before"] = round(load_before[0], 2)
        results["machine"]["load_average_1min_after"] = round(os.getloadavg()[0], 2)
    except PatriotError as error:
        print(f"benchmarks/people_detector.py: {error}", file=sys.stderr)
        return 2
    print(json.dumps(results, indent=2))
    write_json(args.out, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
