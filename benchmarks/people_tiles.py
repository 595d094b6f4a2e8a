"""Benchmark of the tiled detector pass for people (:mod:`patriot.pipelines.ground_tiles`): recall
of the deck crew against their distance from the camera, with and without tiles, the detector's
time per camera frame for each, and the people rows of the evaluation's people-and-vehicles table
(:mod:`patriot.evaluation.ground_metrics`) from the ``hrnet`` pipeline.

1. **Recall** on ``--recall-scenario`` rendered at full size (1920×1080), its first
   ``--recall-frames`` time steps, the ``--recall-cameras`` of its rig: each truth person box (the render's
   labelled visible box) is matched one-to-one (SciPy's Hungarian ``linear_sum_assignment`` on
   IoU, torchvision's ``ops.box_iou``) to the detector stage's person boxes of that camera and
   frame above the pipeline's score threshold; a match needs IoU ≥ ``--iou`` (0.3; no
   centre-in-box fallback). Recall is reported per bin of the person's distance from the camera
   centre (metres, to the person's deck position) and of its box height in the frame, with the
   truth boxes' median height, the matched boxes' scores, the
   unmatched person boxes per camera frame (false positives), and the same recall at the detector's own floor
   (``diagnostic_score``) to show whether a miss is a low score or no box at all; recall and
   unmatched boxes over a ladder of scores (a description of the scores, not a threshold choice:
   thresholds are chosen on validation scenarios).
2. **Detector seconds per camera frame**: the detector stage's own clock (all cameras of a time
   step in one batch, tiles too), median over the time steps after a warm-up one.
3. **People rows**: the ``hrnet`` pipeline (outline refinement off: it touches only the aircraft)
   tracked over ``--eval-frames`` time steps of ``--eval-scenario`` (a validation scenario with
   crew) rendered at full size with the ``--eval-cameras`` that see its crew, scored
   as ``patriot eval`` scores it (:func:`patriot.evaluation.ground_metrics.evaluate_ground`).

Prints JSON and writes it atomically to ``--out`` with the machine's load average before and after.

    .venv/bin/python benchmarks/people_tiles.py --threads 2
"""

from __future__ import annotations

import argparse
import inspect
import itertools
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import torchvision
from scipy.optimize import linear_sum_assignment

from patriot.cli import main as patriot_main
from patriot.data.crops import fit_size
from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from patriot.evaluation.ground_metrics import evaluate_ground, seen_in_boxes
from patriot.io import write_json
from patriot.models.detector import DetectorConfig
from patriot.pipelines.ground_tiles import TileLayout, tile_layout
from patriot.pipelines.hrnet import build_hrnet_pipeline
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import load_images, run_pipeline
from patriot.pipelines.topdown import DetectorStage

REPO = Path(__file__).resolve().parents[1]
DISTANCE_BINS_M = (0.0, 50.0, 100.0, 150.0, float("inf"))
HEIGHT_BINS_PX = (0.0, 20.0, 40.0, float("inf"))  # the truth box's height in the frame
DIAGNOSTIC_SCORE = 0.05  # the shipped detector's own score floor (DetectorConfig.score_threshold)
SCORE_LADDER = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3)  # recall and unmatched boxes at each (not a choice)
PIPELINE_SCORE = inspect.signature(build_hrnet_pipeline).parameters["score_threshold"].default


def render(scenario: Path, out: Path, frames: int, cameras: list[str]) -> RenderedDataset:
    """``scenario`` rendered at full size, its first ``frames`` time steps, ``cameras`` of its rig."""
    argv = ["render", str(scenario), "--out", str(out), "--max-frames", str(frames), "--quiet"]
    argv += ["--cameras", *cameras]
    if patriot_main(argv) != 0:
        raise PatriotError(f"could not render {scenario}")
    return RenderedDataset(out)


def layout_name(layout: TileLayout | None) -> str:
    return "full frame" if layout is None else f"full frame + {layout.columns}x{layout.rows} tiles"


def match_boxes(truth: np.ndarray, found: np.ndarray, iou: float) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one match of truth boxes (n, 4) to ``found`` (m, 4) maximising IoU → (n,) bool, the
    truth boxes matched at IoU ≥ ``iou``, and (n,) the index of each one's match (−1: none)."""
    matched, column = np.zeros(len(truth), dtype=bool), np.full(len(truth), -1)
    if len(truth) == 0 or len(found) == 0:
        return matched, column
    overlap = torchvision.ops.box_iou(
        torch.from_numpy(truth).float(), torch.from_numpy(found).float()
    ).numpy()
    rows, cols = linear_sum_assignment(-overlap)
    good = overlap[rows, cols] >= iou
    matched[rows[good]] = True
    column[rows[good]] = cols[good]
    return matched, column


def recall_study(
    dataset: RenderedDataset, layout: TileLayout | None, iou: float, device: torch.device
) -> dict[str, object]:
    """Recall per distance bin, unmatched boxes and detector seconds per camera frame for ``layout``."""
    stage = DetectorStage.load(
        None,
        device,
        score_threshold=PIPELINE_SCORE,
        share=False,
        ground_tiles=layout,
        ground_score_threshold=DIAGNOSTIC_SCORE,
        max_ground_detections=500,
        people_detector=False,  # this detector's own person boxes (the people detector: people_detector.py)
    )
    # per truth person box: distance m, box height px, matched, matched at the diagnostic score, its score
    truth_rows: list[tuple[float, float, bool, bool, float | None]] = []
    seconds, unmatched, unmatched_any, camera_frames = [], 0, 0, 0
    input_scale = None
    ladder = {score: [0, 0] for score in SCORE_LADDER}  # score → [truth boxes matched, unmatched boxes]
    for index, frame_set in enumerate(dataset.frames()):
        images = load_images(frame_set.image_paths)
        if input_scale is None:
            input_scale = people_scale(stage.config, next(iter(images.values())).shape, layout)
        stage(images)
        if index > 0:  # the first step is a warm-up (oneDNN primitive creation)
            seconds.append(stage.last_seconds / len(images))
        positions = {a.id: np.array([a.x, a.y, 0.0]) for a in frame_set.truth.assets}
        for name in images:
            camera = dataset.camera_by_name[name]
            camera_frames += 1
            people = [b for b in frame_set.boxes if b.camera == name and b.class_name == "person"]
            truth = np.array([b.bbox for b in people], float).reshape(-1, 4)
            found = stage.last_ground[name]
            person = np.array([c == "person" for c in found.class_names], dtype=bool)
            confident = person & (found.confidence >= PIPELINE_SCORE)
            hit, _ = match_boxes(truth, found.boxes[confident], iou)
            hit_any, column = match_boxes(truth, found.boxes[person], iou)
            unmatched += int(confident.sum()) - int(hit.sum())
            unmatched_any += int(person.sum()) - int(hit_any.sum())
            for score, tally in ladder.items():
                above = person & (found.confidence >= score)
                matched, _ = match_boxes(truth, found.boxes[above], iou)
                tally[0] += int(matched.sum())
                tally[1] += int(above.sum()) - int(matched.sum())
            scores = found.confidence[person]
            for box, b, ok, ok_any, j in zip(truth, people, hit, hit_any, column, strict=True):
                distance = float(np.linalg.norm(positions[b.asset_id] - camera.center))
                score = float(scores[j]) if ok_any else None
                truth_rows.append((distance, float(box[3] - box[1]), bool(ok), bool(ok_any), score))
    total = len(truth_rows)
    found_scores = [row[4] for row in truth_rows if row[4] is not None]
    return {
        "layout": layout_name(layout),
        "people_scale_vs_full_frame": input_scale,
        "recall_by_distance": binned(truth_rows, 0, DISTANCE_BINS_M, "distance_m"),
        "recall_by_box_height": binned(truth_rows, 1, HEIGHT_BINS_PX, "box_height_px"),
        "truth_boxes": total,
        "by_score_threshold": [
            {
                "score": score,
                "recall_pct": percent(tally[0], total),
                "unmatched_person_boxes_per_camera_frame": round(tally[1] / max(camera_frames, 1), 3),
            }
            for score, tally in ladder.items()
        ],
        "recall_pct": percent(sum(r[2] for r in truth_rows), total),
        "recall_at_diagnostic_score_pct": percent(sum(r[3] for r in truth_rows), total),
        "matched_person_score_median": round(statistics.median(found_scores), 3) if found_scores else None,
        "matched_person_score_max": round(max(found_scores), 3) if found_scores else None,
        "unmatched_person_boxes_per_camera_frame": round(unmatched / max(camera_frames, 1), 3),
        "unmatched_person_boxes_per_camera_frame_at_diagnostic_score": round(
            unmatched_any / max(camera_frames, 1), 3
        ),
        "detector_seconds_per_camera_frame": round(statistics.median(seconds), 4) if seconds else None,
    }


def people_scale(config: DetectorConfig, shape: tuple[int, ...], layout: TileLayout | None) -> float:
    """How much larger a person is in the detector's input from a tile than from the full frame."""
    height, width = shape[:2]
    if layout is None:
        return 1.0
    tile = layout.tiles(width, height)[0]
    tile_w, tile_h = tile.x1 - tile.x0, tile.y1 - tile.y0
    full = fit_size(width, height, config.min_size, config.max_size)[0] / width
    return round(fit_size(tile_w, tile_h, config.min_size, config.max_size)[0] / tile_w / full, 3)


def percent(count: int, total: int) -> float | None:
    return round(100.0 * count / total, 1) if total else None


def binned(rows: list[tuple], key: int, edges: tuple[float, ...], label: str) -> list[dict[str, object]]:
    """Recall (at the pipeline's score and at the diagnostic one) of ``rows`` binned on column ``key``."""
    out = []
    for low, high in itertools.pairwise(edges):
        inside = [r for r in rows if low <= r[key] < high]
        heights = [r[1] for r in inside]
        out.append(
            {
                label: f"{low:g}-{high:g}" if np.isfinite(high) else f"{low:g}+",
                "truth_boxes": len(inside),
                "median_box_height_px": round(statistics.median(heights), 1) if heights else None,
                "recall_pct": percent(sum(r[2] for r in inside), len(inside)),
                "recall_at_diagnostic_score_pct": percent(sum(r[3] for r in inside), len(inside)),
            }
        )
    return out


def people_rows(dataset: RenderedDataset, layout: TileLayout | None, device: str) -> dict[str, object]:
    """The ``person`` row of the people-and-vehicles table for the ``hrnet`` pipeline with ``layout``."""
    tiles = None if layout is None else (layout.columns, layout.rows)
    pipeline = build_pipeline(
        "hrnet",
        outline=False,
        ground_tiles=tiles,
        device=device,
        share_detections=False,
        people_detector=False,
    )
    start = time.perf_counter()
    run = run_pipeline(dataset, pipeline, progress=False)
    seconds = time.perf_counter() - start
    truth = sorted(dataset.truth.values(), key=lambda r: r.frame)
    rows = evaluate_ground(truth, run.tracked, seen=seen_in_boxes(dataset.frames()))
    person = rows.get("person")
    return {
        "layout": layout_name(layout),
        "person": None if person is None else person.to_json(),
        "pipeline_seconds_per_time_step": round(seconds / len(dataset), 3),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--recall-scenario", type=Path, default=REPO / "benchmarks/scenarios/crew-noon.json")
    parser.add_argument(
        "--recall-frames",
        type=int,
        default=3,
        help="time steps (default 3; the first is a warm-up for the timing)",
    )
    parser.add_argument(
        "--eval-scenario",
        type=Path,
        default=REPO / "src/patriot/synth/scenarios/validation/val_crew_tow_bow.json",
    )
    parser.add_argument(
        "--recall-cameras",
        default="pano_1,pano_2,pano_4,fixed_fwd,fixed_aft",
        help="cameras rendered for the recall (default: those of the island rig that see its crew)",
    )
    parser.add_argument(
        "--eval-cameras", default="pano_1,pano_2,fixed_fwd", help="cameras rendered for the people rows"
    )
    parser.add_argument(
        "--eval-frames",
        type=int,
        default=5,
        help="time steps tracked for the people rows (default 5; 0: none)",
    )
    parser.add_argument(
        "--tiles", default="none,2x2,3x3", help="comma-separated layouts, 'none' for the full frame only"
    )
    parser.add_argument(
        "--iou", type=float, default=0.3, help="IoU a detection needs with a truth box (default 0.3)"
    )
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks/results/people_tiles.json")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        layouts = [
            None if t.strip() == "none" else tile_layout(t.strip())
            for t in args.tiles.split(",")
            if t.strip()
        ]
        load_before = os.getloadavg()
        results: dict[str, object] = {
            "machine": {"cpus": os.cpu_count(), "threads": args.threads, "device": args.device},
            "score_threshold": PIPELINE_SCORE,
            "diagnostic_score": DIAGNOSTIC_SCORE,
            "match": f"one-to-one, IoU >= {args.iou:g} with the truth person box (no centre-in-box fallback)",
        }
        with tempfile.TemporaryDirectory() as scratch:
            recall_data = render(
                args.recall_scenario,
                Path(scratch) / "recall",
                args.recall_frames,
                args.recall_cameras.split(","),
            )
            results["recall"] = {
                "scenario": str(args.recall_scenario.relative_to(REPO)),
                "time_steps": len(recall_data),
                "cameras": sorted(recall_data.camera_by_name),
                "resolution": "1920x1080",
                "layouts": [
                    recall_study(recall_data, layout, args.iou, torch.device(args.device))
                    for layout in layouts
                ],
            }
            if args.eval_frames > 0:
                eval_data = render(
                    args.eval_scenario, Path(scratch) / "eval", args.eval_frames, args.eval_cameras.split(",")
                )
                results["people_rows"] = {
                    "scenario": str(args.eval_scenario.relative_to(REPO)),
                    "time_steps": len(eval_data),
                    "cameras": sorted(eval_data.camera_by_name),
                    "resolution": "1920x1080",
                    "pipeline": "hrnet, outline off",
                    "layouts": [people_rows(eval_data, layout, args.device) for layout in layouts],
                }
        results["machine"]["load_average_1min_before"] = round(load_before[0], 2)
        results["machine"]["load_average_1min_after"] = round(os.getloadavg()[0], 2)
    except PatriotError as error:
        print(f"benchmarks/people_tiles.py: {error}", file=sys.stderr)
        return 2
    print(json.dumps(results, indent=2))
    write_json(args.out, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
