"""The detector's input size at inference, chosen on validation images: the Faster R-CNN detector
(:mod:`patriot.models.detector`) resizes every frame to ``min_size × max_size`` (its checkpoint's
config) before its backbone, so the input size sets how many pixels a far aircraft has. A
network trained at one size may find small aircraft better when frames go in larger (its anchors
start at 16 px), at a cost that grows with the pixels.

For each ``--sizes`` long side (short side 9/16 of it, the rig's aspect), on every image of
``--val`` (a COCO dataset directory with the aircraft classes, never an evaluation scene):

- COCO box AP @[.5:.95] over the aircraft classes and per class (pycocotools, detections from
  the checkpoint's own floor score up);
- at the pipelines' score (:data:`PIPELINE_SCORE`): recall of the aircraft boxes (one-to-one,
  SciPy's Hungarian assignment on torchvision's box IoU, IoU ≥ 0.5, any aircraft class), the share
  of the matched boxes with the right class, unmatched aircraft boxes per image;
- the process CPU seconds per image (one torch thread).

``--scores per-class,grouped`` measures each size also with the aircraft classes scored as one
(:class:`~patriot.models.detector.DetectorConfig` ``grouped_classes``: a region's score is the sum
of the aircraft types' probabilities), on the same images:

    .venv/bin/python benchmarks/detector_input_size.py --sizes 512 --scores per-class,grouped \\
        --out benchmarks/results/detector_grouped_scores.json

The chosen size is the one with the highest aircraft AP (COCO's summary of recall and precision
over the scores, so no threshold enters the choice). With ``--write CKPT`` a copy of the
checkpoint with that input size in its config, and the choice in its history, is written
(float16, as shipped). Prints JSON and writes it atomically to ``--out``.

    .venv/bin/python benchmarks/detector_input_size.py --checkpoint runs/weights_det2/detector.pt \\
        --val runs/dataC/val --sizes 512,640,768 --write runs/weights_det2/detector-sized.pt
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from people_tiles import match_boxes
from pycocotools.cocoeval import COCOeval

from patriot.data.coco_dataset import CocoSet, load_coco
from patriot.errors import PatriotError
from patriot.evaluation.coco_scores import ground_truth
from patriot.io import write_json
from patriot.models import build_model
from patriot.models.checkpoint import fast_layout, load_checkpoint, load_weights, save_checkpoint
from patriot.models.detector import DetectorConfig, detect
from patriot.synth.scenario import AIRCRAFT_CLASSES

PIPELINE_SCORE = 0.3  # the top-down pipelines' aircraft score (pipelines.topdown.DetectorStage)
MATCH_IOU = 0.5
SCORINGS = {"per-class": False, "grouped": True}  # --scores: DetectorConfig.grouped_classes off / on
ASPECT = 9 / 16  # short side per long side: the rig's 16:9 frames


@dataclass(frozen=True)
class SizeRow:
    """One input size on the validation images. AP: COCO box AP @[.5:.95]; recall, class right and
    false boxes at :data:`PIPELINE_SCORE`; ``cpu_s_per_image``: process CPU seconds an image."""

    max_size: int
    min_size: int
    grouped: bool
    ap_aircraft: float
    ap50_aircraft: float
    ap_small_aircraft: float
    ap_by_class: dict[str, float]
    recall: float
    class_right_of_found: float
    false_per_image: float
    cpu_s_per_image: float


def sized(config: DetectorConfig, max_size: int) -> DetectorConfig:
    """``config`` with frames resized to ``max_size`` on the long side (9/16 of it on the short)."""
    return dataclasses.replace(config, min_size=round(max_size * ASPECT), max_size=int(max_size))


def coco_ap(truth, results: list[dict], image_ids: list[int], category_ids: list[int]) -> np.ndarray:
    """pycocotools' 12 box summary numbers over ``category_ids`` (zeros without results)."""
    if not results:
        return np.zeros(12)
    with contextlib.redirect_stdout(io.StringIO()):
        evaluator = COCOeval(truth, truth.loadRes(results), "bbox")
        evaluator.params.imgIds = image_ids
        evaluator.params.catIds = category_ids
        evaluator.evaluate()
        evaluator.accumulate()
        evaluator.summarize()
    return np.maximum(evaluator.stats, 0.0)  # −1 where a size class has no object


def measure(checkpoint: Path, data: CocoSet, max_size: int, grouped: bool = False) -> SizeRow:
    """Every image of ``data`` through the detector at ``max_size``; ``grouped``: the aircraft
    classes scored as one (:class:`~patriot.models.detector.DetectorConfig` ``grouped_classes``)."""
    saved = load_checkpoint(checkpoint, "detector")
    config = sized(saved.model_config(), max_size)
    aircraft_classes = tuple(name for name in AIRCRAFT_CLASSES if name in config.class_names)
    config = dataclasses.replace(config, grouped_classes=aircraft_classes if grouped else ())
    model = build_model("detector", config)
    load_weights(model, saved.state_dict, str(checkpoint))
    model = fast_layout(model).eval()
    category_of = {c["name"]: k for k, c in data.categories.items()}
    aircraft = [name for name in AIRCRAFT_CLASSES if name in category_of]
    image_ids = sorted(data.images)
    results: list[dict] = []
    found = right = total = unmatched = 0
    start = time.process_time()
    for image_id in image_ids:
        detections = detect(model, config, {"frame": data.read_image(image_id)}, "cpu")["frame"]
        keep = [i for i, name in enumerate(detections.class_names) if name in aircraft]
        for i in keep:
            x0, y0, x1, y1 = (float(v) for v in detections.boxes[i])
            results.append(
                {
                    "image_id": int(image_id),
                    "category_id": category_of[detections.class_names[i]],
                    "bbox": [x0, y0, x1 - x0, y1 - y0],
                    "score": float(detections.confidence[i]),
                }
            )
        confident = [i for i in keep if detections.confidence[i] >= PIPELINE_SCORE]
        truth_rows = [
            (ann["bbox"], data.categories[ann["category_id"]]["name"])
            for ann in data.annotations[image_id]
            if data.categories[ann["category_id"]]["name"] in aircraft
        ]
        truth_boxes = np.array([[x, y, x + w, y + h] for (x, y, w, h), _ in truth_rows], dtype=float).reshape(
            -1, 4
        )
        matched, column = match_boxes(truth_boxes, detections.boxes[confident].reshape(-1, 4), MATCH_IOU)
        total += len(truth_rows)
        found += int(matched.sum())
        right += sum(
            detections.class_names[confident[column[k]]] == truth_rows[k][1] for k in np.flatnonzero(matched)
        )
        unmatched += len(confident) - int(matched.sum())
    cpu = (time.process_time() - start) / len(image_ids)
    truth = ground_truth(data, image_ids, keypoints=False)
    pooled = coco_ap(truth, results, image_ids, [category_of[name] for name in aircraft])
    return SizeRow(
        max_size=config.max_size,
        min_size=config.min_size,
        grouped=grouped,
        ap_aircraft=round(float(pooled[0]), 4),
        ap50_aircraft=round(float(pooled[1]), 4),
        ap_small_aircraft=round(float(pooled[3]), 4),
        ap_by_class={
            name: round(float(coco_ap(truth, results, image_ids, [category_of[name]])[0]), 4)
            for name in aircraft
        },
        recall=round(found / max(total, 1), 4),
        class_right_of_found=round(right / max(found, 1), 4),
        false_per_image=round(unmatched / len(image_ids), 3),
        cpu_s_per_image=round(cpu, 3),
    )


def choose(rows: list[SizeRow]) -> SizeRow:
    """The size with the highest aircraft AP (the smaller size on a tie: it costs less), among the
    per-class rows where there are any (grouped scores are judged on recall, not AP: their one
    class a region makes the per-class AP no fair comparison)."""
    pool = [row for row in rows if not row.grouped] or rows
    return max(pool, key=lambda row: (row.ap_aircraft, -row.max_size))


def write_sized(checkpoint: Path, chosen: SizeRow, rows: list[SizeRow], val: Path, out: Path) -> None:
    """A copy of ``checkpoint`` whose config resizes frames to the chosen size, the choice and its
    numbers appended to its history."""
    saved = load_checkpoint(checkpoint, "detector")
    config = sized(saved.model_config(), chosen.max_size)
    entry = {
        "event": "input size chosen",
        "on": str(val),
        "rule": "highest COCO box AP over the aircraft classes",
        "min_size": config.min_size,
        "max_size": config.max_size,
        "ap_aircraft_by_max_size": {str(row.max_size): row.ap_aircraft for row in rows if not row.grouped},
    }
    save_checkpoint(
        out,
        dataclasses.replace(saved, config=config.to_json(), history=[*saved.history, entry], training=None),
        half=True,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--checkpoint", type=Path, default=Path("src/patriot/weights/detector.pt"))
    parser.add_argument("--val", type=Path, default=Path("runs/dataC/val"), help="a COCO validation dataset")
    parser.add_argument("--sizes", default="512,640,768", help="long sides to try, px (default 512,640,768)")
    parser.add_argument(
        "--scores",
        default="per-class",
        help="aircraft scoring to try, comma-separated: per-class (torchvision's) and/or grouped "
        "(the aircraft classes scored as one; default per-class)",
    )
    parser.add_argument("--write", type=Path, help="write the checkpoint at the chosen size here")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/detector_input_size.json"))
    args = parser.parse_args(argv)
    try:
        sizes = [int(value) for value in args.sizes.split(",")]
    except ValueError:
        print(
            f"benchmarks/detector_input_size.py: --sizes {args.sizes!r}: not comma-separated integers",
            file=sys.stderr,
        )
        return 2
    if not sizes or min(sizes) < 64:
        print(
            f"benchmarks/detector_input_size.py: --sizes {args.sizes!r}: each at least 64 px", file=sys.stderr
        )
        return 2
    scorings = args.scores.split(",")
    if not scorings or any(name not in SCORINGS for name in scorings):
        print(
            f"benchmarks/detector_input_size.py: --scores {args.scores!r}: choose from {', '.join(SCORINGS)}",
            file=sys.stderr,
        )
        return 2
    if args.write is not None and args.write.resolve() == args.checkpoint.resolve():
        print("benchmarks/detector_input_size.py: --write would replace --checkpoint", file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    try:
        load_checkpoint(args.checkpoint, "detector")
        data = load_coco(args.val)
        rows = []
        for size in sizes:
            for scoring in scorings:
                rows.append(measure(args.checkpoint, data, size, grouped=SCORINGS[scoring]))
                print(json.dumps(dataclasses.asdict(rows[-1])), file=sys.stderr, flush=True)
    except PatriotError as error:
        print(f"benchmarks/detector_input_size.py: {error}", file=sys.stderr)
        return 2
    chosen = choose(rows)
    result = {
        "checkpoint": str(args.checkpoint),
        "val": str(args.val),
        "images": len(data.images),
        "pipeline_score": PIPELINE_SCORE,
        "machine": {"cpus": os.cpu_count(), "threads": 1, "load_average_1min": round(os.getloadavg()[0], 2)},
        "rows": [dataclasses.asdict(row) for row in rows],
        "chosen_max_size": chosen.max_size,
    }
    if args.write is not None:
        write_sized(args.checkpoint, chosen, rows, args.val, args.write)
        result["written"] = str(args.write)
    print(json.dumps(result, indent=2))
    write_json(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
