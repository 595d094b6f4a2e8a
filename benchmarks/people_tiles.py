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
from dataclasses import dataclass, field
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


def shipped_stage_and_datasets(device: str, paths: list[Path]):
    """The people detector from the shipped ``people.pt`` and the rendered datasets at ``paths``
    (a PatriotError where there is no ``people.pt`` or a path is no dataset)."""
    from patriot.data.rendered import RenderedDataset
    from patriot.pipelines.people_stage import load_people_stage

    stage = load_people_stage(None, torch.device(device))
    if stage is None:
        raise PatriotError("no people.pt in the weights directory")
    return stage, [RenderedDataset(path) for path in paths]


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


@dataclass
class PersonRecall:
    """Truth person boxes matched to one detector's person boxes, camera frame by camera frame.

    ``rows``: per truth box (distance m from the camera, box height px, matched at ``threshold``,
    matched at any score, its matched box's score or None); ``ladder``: each of ``ladder_scores``
    → [truth boxes matched, unmatched boxes]; ``unmatched`` / ``unmatched_any``: person boxes matching no truth
    box at ``threshold`` / at any score."""

    threshold: float
    iou: float
    ladder_scores: tuple[float, ...]
    rows: list[tuple[float, float, bool, bool, float | None]] = field(default_factory=list)
    ladder: dict[float, list[int]] = field(init=False)
    unmatched: int = 0
    unmatched_any: int = 0
    camera_frames: int = 0

    def __post_init__(self) -> None:
        self.ladder = {score: [0, 0] for score in self.ladder_scores}

    def add(self, frame_set, camera, found_boxes: np.ndarray, found_scores: np.ndarray) -> None:
        """One camera frame: ``found_boxes`` (n, 4) xyxy px and ``found_scores`` (n,) are its
        person boxes at every score the detector gave."""
        self.camera_frames += 1
        positions = {a.id: np.array([a.x, a.y, 0.0]) for a in frame_set.truth.assets}
        people = [b for b in frame_set.boxes if b.camera == camera.name and b.class_name == "person"]
        truth = np.array([b.bbox for b in people], float).reshape(-1, 4)
        confident = found_scores >= self.threshold
        hit, _ = match_boxes(truth, found_boxes[confident], self.iou)
        hit_any, column = match_boxes(truth, found_boxes, self.iou)
        self.unmatched += int(confident.sum()) - int(hit.sum())
        self.unmatched_any += len(found_boxes) - int(hit_any.sum())
        for score, tally in self.ladder.items():
            above = found_scores >= score
            matched, _ = match_boxes(truth, found_boxes[above], self.iou)
            tally[0] += int(matched.sum())
            tally[1] += int(above.sum()) - int(matched.sum())
        for box, b, ok, ok_any, j in zip(truth, people, hit, hit_any, column, strict=True):
            distance = float(np.linalg.norm(positions[b.asset_id] - camera.center))
            score = float(found_scores[j]) if ok_any else None
            self.rows.append((distance, float(box[3] - box[1]), bool(ok), bool(ok_any), score))

    def per_camera_frame(self, count: int) -> float:
        return round(count / max(self.camera_frames, 1), 3)

    def summary(self) -> dict[str, object]:
        """The recall bins, the score ladder, the overall recalls and the matched scores' median."""
        total = len(self.rows)
        scores = [r[4] for r in self.rows if r[4] is not None]
        return {
            "recall_by_distance": binned(self.rows, 0, DISTANCE_BINS_M, "distance_m"),
            "recall_by_box_height": binned(self.rows, 1, HEIGHT_BINS_PX, "box_height_px"),
            "truth_boxes": total,
            "by_score_threshold": [
                {
                    "score": score,
                    "recall_pct": percent(tally[0], total),
                    "unmatched_person_boxes_per_camera_frame": self.per_camera_frame(tally[1]),
                }
                for score, tally in self.ladder.items()
            ],
            "recall_pct": percent(sum(r[2] for r in self.rows), total),
            "recall_at_diagnostic_score_pct": percent(sum(r[3] for r in self.rows), total),
            "matched_person_score_median": round(statistics.median(scores), 3) if scores else None,
            "matched_person_score_max": round(max(scores), 3) if scores else None,
            "unmatched_person_boxes_per_camera_frame": self.per_camera_frame(self.unmatched),
        }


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
    recall = PersonRecall(PIPELINE_SCORE, iou, SCORE_LADDER)
    seconds: list[float] = []
    input_scale = None
    for index, frame_set in enumerate(dataset.frames()):
        images = load_images(frame_set.image_paths)
        if input_scale is None:
            input_scale = people_scale(stage.config, next(iter(images.values())).shape, layout)
        stage(images)
        if index > 0:  # the first step is a warm-up (oneDNN primitive creation)
            seconds.append(stage.last_seconds / len(images))
        for name in images:
            found = stage.last_ground[name]
            person = np.array([c == "person" for c in found.class_names], dtype=bool)
            recall.add(frame_set, dataset.camera_by_name[name], found.boxes[person], found.confidence[person])
    return {
        "layout": layout_name(layout),
        "people_scale_vs_full_frame": input_scale,
        **recall.summary(),
        "unmatched_person_boxes_per_camera_frame_at_diagnostic_score": recall.per_camera_frame(
            recall.unmatched_any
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
