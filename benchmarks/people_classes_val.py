"""The people detector's classes on the validation splits, one checkpoint beside another: person
boxes on ``--person-val`` (data C's validation frames), vehicle boxes per class on
``--vehicle-val`` (the vehicle-rich set's validation frames), and the time of one pass on a
1920×1080 frame.

Each checkpoint is scored as its training validates it
(:func:`patriot.training.tasks_people.validate_people`: whole frames at the network's input
width, COCO box AP by pycocotools, recall / unmatched boxes a frame / F1 over a score ladder,
truth matched one to one at IoU ≥ 0.3 by SciPy's Hungarian method), every frame of each split;
beside the ladders, the row at the checkpoint's own per-class threshold. The time: the median of
``--repeats`` passes (after one warm-up) of :func:`patriot.models.people.detect_people` on one
1920×1080 frame, at ``--threads`` torch threads.

    PYTHONPATH=src .venv/bin/python benchmarks/people_classes_val.py \
        --checkpoints src/patriot/weights/people.pt runs/people/people4c.pt \
        --person-val /work/main/runs/dataC/val --vehicle-val runs/dataV/val \
        --out benchmarks/results/people_classes_val.json

Prints JSON and writes it atomically to ``--out`` with the machine's load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from patriot.data.coco_dataset import load_coco
from patriot.errors import PatriotError
from patriot.io import write_json
from patriot.models.checkpoint import load_model
from patriot.models.people import PERSON, detect_people
from patriot.training.tasks_people import validate_people

FRAME_SIZE = (1080, 1920)  # the pass timed: one camera frame (height, width)


def at_threshold(ladder: list[dict[str, Any]], threshold: float) -> dict[str, Any] | None:
    """The ladder's row at ``threshold`` (None where the ladder has no such score)."""
    return next((row for row in ladder if abs(row["score"] - threshold) < 1e-9), None)


def scored(checkpoint: Path, person_val: Path, vehicle_val: Path | None, repeats: int) -> dict[str, Any]:
    model, saved = load_model(checkpoint, "people", "cpu")
    config = saved.model_config()
    thresholds = dict(zip(config.classes, config.thresholds(), strict=True))
    device = torch.device("cpu")
    result: dict[str, Any] = {
        "weights": str(checkpoint),
        "classes": list(config.classes),
        "thresholds": thresholds,
    }
    person_data = load_coco(person_val)
    people = validate_people(model, config, person_data, sorted(person_data.images), device)
    result["person"] = {
        "val": str(person_val),
        "frames": len(person_data.images),
        "boxes": people["people"],
        **{k: people[k] for k in ("bbox_AP", "bbox_AP50", "bbox_AP75", "best_f1", "best_f1_score")},
        "at_own_threshold": at_threshold(people["ladder"], thresholds[PERSON]),
        "ladder": people["ladder"],
    }
    vehicles = [c for c in config.classes if c != PERSON]
    if vehicles and vehicle_val is not None:
        vehicle_data = load_coco(vehicle_val)
        metrics = validate_people(model, config, vehicle_data, sorted(vehicle_data.images), device)
        result["vehicles"] = {
            "val": str(vehicle_val),
            "frames": len(vehicle_data.images),
            **{
                name: {
                    **{k: v for k, v in metrics["classes"][name].items() if k != "ladder"},
                    "at_own_threshold": at_threshold(metrics["classes"][name]["ladder"], thresholds[name]),
                    "ladder": metrics["classes"][name]["ladder"],
                }
                for name in vehicles
            },
        }
    frame = np.random.default_rng(0).integers(0, 256, (*FRAME_SIZE, 3), dtype=np.uint8)
    seconds = []
    for index in range(repeats + 1):
        start = time.perf_counter()
        detect_people(model, config, {"cam": frame}, device)
        if index > 0:  # the first pass is a warm-up (oneDNN primitive creation)
            seconds.append(time.perf_counter() - start)
    result["seconds_per_1080p_frame"] = round(statistics.median(seconds), 4)
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--checkpoints", type=Path, nargs="+", required=True, help="people detector files")
    parser.add_argument("--person-val", type=Path, required=True, help="validation set with person boxes")
    parser.add_argument("--vehicle-val", type=Path, help="validation set with vehicle boxes")
    parser.add_argument("--repeats", type=int, default=5, help="timed passes (default 5)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        for path in args.checkpoints:
            if not path.is_file():
                raise PatriotError(f"{path}: no such checkpoint file")
        for path in (args.person_val, args.vehicle_val):
            if path is not None and not (path / "annotations.json").is_file():
                raise PatriotError(f"{path}: not a dataset directory (no annotations.json)")
        if args.repeats < 1:
            raise PatriotError(f"--repeats {args.repeats}: at least 1")
        load_before = os.getloadavg()
        results: dict[str, Any] = {
            "machine": {"cpus": os.cpu_count(), "threads": args.threads, "device": "cpu"},
            "checkpoints": [
                scored(p, args.person_val, args.vehicle_val, args.repeats) for p in args.checkpoints
            ],
        }
        results["machine"]["load_average_1min_before"] = round(load_before[0], 2)
        results["machine"]["load_average_1min_after"] = round(os.getloadavg()[0], 2)
    except PatriotError as error:
        print(f"benchmarks/people_classes_val.py: {error}", file=sys.stderr)
        return 2
    print(json.dumps(results, indent=2))
    write_json(args.out, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
