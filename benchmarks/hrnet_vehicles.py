"""Where the ``hrnet`` pipeline loses the vehicles, stage by stage, on rendered validation clips.

    patriot render src/patriot/synth/scenarios/validation/val_crew_tow_bow.json --out /tmp/tow --scale 0.5
    patriot render benchmarks/scenarios/vehicles-towing.json --out /tmp/towing --scale 0.5 --max-frames 8
    PYTHONPATH=src .venv/bin/python benchmarks/hrnet_vehicles.py --data /tmp/tow /tmp/towing \
        --steps 6 --vehicle-score 0.3 0.15 --out benchmarks/results/hrnet_vehicles_moving.json

and ``vehicles-dusk.json`` (``--max-frames 8``), ``vehicles-parked-low.json`` and
``vehicles-parked-high.json`` (``--max-frames 4``) the same way, ``--steps 4`` into
``hrnet_vehicles_dusk_parked.json``; the boxes alone with tiles (val-crew-tow-bow, towing and
parked-high): ``--steps 3 --tiles 2x2 3x3 --no-pipeline`` into ``hrnet_vehicles_tiles.json``.

``--people-checkpoint CKPT``: a people detector with vehicle classes (``patriot train people
--classes person,tractor,fuel_truck,spotting_dolly``) gives the vehicle boxes instead: measurement
1 is its vehicle boxes (decoded at :data:`RAW_SCORE`), measurement 2 runs the pipeline with it (its
vehicle boxes at the per-class thresholds its training chose on validation, the Faster R-CNN's
vehicle boxes dropped; the row ``people_detector``) and the labelled boxes; ``--vehicle-score`` is
then not used; ``--no-labelled`` leaves out the labelled row (the same as the Faster R-CNN
run's). The moving clips (``--steps 6``) into ``hrnet_vehicles_people_detector_moving.json``, dusk
and parked (``--steps 4``) into ``hrnet_vehicles_people_detector_dusk_parked.json``.

``--labelled-only``: the pipeline on the labelled boxes alone (no detector measurement, no
detector rows), for longer clips: the moving clips (val-crew-tow-bow, towing, dusk) rendered
with ``--max-frames 12`` at ``--steps 12`` into ``hrnet_vehicles_labelled_long_moving.json``, the
parked ones (``--max-frames 8``) at ``--steps 8`` into ``hrnet_vehicles_labelled_long_parked.json``.

``--data``: rendered datasets (``patriot render``; the validation scenarios, e.g.
``val_crew_tow_bow.json`` and ``benchmarks/scenarios/vehicles-*.json`` at ``--scale 0.5``), their
first ``--steps`` time steps. Two measurements per dataset:

1. **Detector boxes.** The shipped Faster R-CNN's full-frame pass at a score of
   :data:`RAW_SCORE` (below every threshold asked about), its vehicle-class boxes against each
   camera's labelled vehicle boxes (the visible mesh's): one to one by SciPy's Hungarian method on
   IoU (torchvision ``ops.box_iou``), a match at IoU ≥ :data:`MATCH_IOU` (0.5, the COCO/PASCAL test
   of "this box is that object") and of the right class. Per ``--vehicle-score`` threshold: the
   recall of the labelled boxes, overall and by the box's visible width in pixels
   (:data:`WIDTH_BINS`), and the false vehicle boxes a camera frame (those overlapping no labelled
   vehicle box by IoU ≥ 0.1). For each labelled box also the best score of a right-class box at
   IoU ≥ 0.5 (0 where none): ``best_score_quantiles``. With ``--tiles`` (``"3x3"``...), the same
   for the full frame's boxes together with those of each layout's overlapping tiles
   (:mod:`patriot.pipelines.ground_tiles`, each tile at the detector's input size), under
   ``tiled``.
2. **The pipeline.** ``hrnet`` (deck solver, outline on, the shipped weights) with its detector's
   vehicle score (``DetectorStage.ground_score_threshold``; the person boxes come from the people
   detector, so this threshold is the vehicles') at each ``--vehicle-score``, and the default
   tracker, over the steps. Per truth vehicle time step, the first stage that lost it:
   ``unseen`` (no camera has a labelled box of it), ``detector`` (no camera has a matched box at
   the threshold), ``placement`` (no fused vehicle pose of the step within 1 m), ``fit`` (no fused
   pose within 1 m with its axis within 5°: yaw modulo 180°), ``tracker`` (the tracked vehicle not
   within 1 m and 5° of heading, or no track), or ``in_spec`` (the tracked vehicle within 1 m and
   5°, whatever the stages before: a track coasts through a step without boxes). Then the report's rows
   (:func:`patriot.evaluation.ground_metrics.evaluate_ground`: within 1 m and 5°, false vehicles a
   step) of the fused and of the tracked vehicles, the tracked share (truth vehicle steps with a
   tracked vehicle within the 5 m match gate), of those the steps whose tracked vehicle has no
   heading (``tracked_heading_unknown_steps``) and whose heading is more than
   :data:`WRONG_END_DEG` off (``tracked_wrong_end_steps``, per vehicle too: a confident wrong
   answer), and the aircraft's row
   (:func:`patriot.evaluation.pose_metrics.evaluate_poses`: within 1 m and 0.5°; None without
   aircraft), which a vehicle threshold must leave as it is. The same with the detector's vehicle boxes replaced by the
   labelled boxes (score 1; the row ``labelled``): what the stages after the detector make of
   boxes that are right.

Prints JSON and writes it atomically to ``--out``. Not run in CI.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torchvision

from patriot.assets import aircraft_classes
from patriot.commands.threads import apply_threads, positive_int
from patriot.data.rendered import FrameSet, RenderedDataset
from patriot.errors import PatriotError
from patriot.evaluation.ground_metrics import evaluate_ground, records_of_classes, seen_in_boxes
from patriot.evaluation.matching import gated_assignment
from patriot.evaluation.pose_metrics import evaluate_poses
from patriot.io import write_json
from patriot.models.detector import detect
from patriot.models.people import detect_people
from patriot.pipelines.ground_assets import VEHICLE_SIZES
from patriot.pipelines.ground_tiles import concatenate, detect_in_tiles, tile_layout
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import default_tracker, load_images, process_step
from patriot.records import DeckPose, Detections, PosesRecord, wrap_deg

MATCH_IOU = 0.5  # a detector box is the labelled object's at this IoU (COCO / PASCAL)
FALSE_IOU = 0.1  # a vehicle box overlapping no labelled vehicle box this much is a false one
RAW_SCORE = 0.02  # the detector pass of measurement 1 keeps every box above this score
WIDTH_BINS = (0, 20, 40, 80)  # visible box width bins, pixels (the last open)
SPEC_M, SPEC_DEG = 1.0, 5.0  # the vehicles' spec
GATE_M = 5.0  # a truth vehicle and an estimate further apart are not matched (the report's gate)
STAGES = ("unseen", "detector", "placement", "fit", "tracker", "in_spec")
VEHICLES = frozenset(VEHICLE_SIZES)


@dataclass(frozen=True)
class BoxMatch:
    """One labelled vehicle box of one camera frame: its visible width (px) and the best score of
    a right-class detector box matched one to one at IoU ≥ :data:`MATCH_IOU` (0: none)."""

    frame: int
    camera: str
    asset_id: str
    width_px: float
    score: float


def vehicle_detections(found: Detections) -> Detections:
    """The vehicle-class boxes of one camera's detections."""
    return found[np.array([c in VEHICLES for c in found.class_names], dtype=bool)]


def match_boxes(
    frame_set: FrameSet, detections: dict[str, Detections], threshold: float
) -> tuple[list[BoxMatch], int]:
    """Each labelled vehicle box of ``frame_set`` with its matched detector box's score (boxes at
    ``threshold`` or above; Hungarian on IoU, right class) and the count of false vehicle boxes."""
    matches, false_boxes = [], 0
    for camera, found in sorted(detections.items()):
        found = vehicle_detections(found)
        found = found[found.confidence >= threshold]
        truth = [b for b in frame_set.boxes if b.camera == camera and b.class_name in VEHICLES]
        truth_boxes = np.array([b.bbox for b in truth], dtype=float).reshape(-1, 4)
        iou = torchvision.ops.box_iou(
            torch.from_numpy(truth_boxes).float(), torch.from_numpy(found.boxes).float()
        ).numpy()
        allowed = iou >= MATCH_IOU
        allowed &= np.array(
            [[t.class_name == c for c in found.class_names] for t in truth], dtype=bool
        ).reshape(allowed.shape)
        pairs = dict(gated_assignment(-iou, allowed))
        for index, box in enumerate(truth):
            score = float(found.confidence[pairs[index]]) if index in pairs else 0.0
            matches.append(
                BoxMatch(frame_set.frame, camera, box.asset_id, float(box.bbox[2] - box.bbox[0]), score)
            )
        overlap = iou.max(axis=0) if len(truth) else np.zeros(len(found))
        false_boxes += int((overlap < FALSE_IOU).sum())
    return matches, false_boxes


def _pct(count: int, total: int) -> float | None:
    return round(100.0 * count / total, 1) if total else None


def recall_table(matches: Sequence[BoxMatch], thresholds: Sequence[float]) -> dict[str, Any]:
    """Per threshold: the recall (%) of the labelled boxes overall and per width bin (a box counts
    when its best matched score reaches the threshold)."""
    out: dict[str, Any] = {}
    edges = (*WIDTH_BINS, math.inf)
    for threshold in thresholds:
        row: dict[str, Any] = {"recall_pct": _pct(sum(m.score >= threshold for m in matches), len(matches))}
        for low, high in itertools.pairwise(edges):
            chosen = [m for m in matches if low <= m.width_px < high]
            row[f"recall_{low}-{high}px_pct"] = _pct(sum(m.score >= threshold for m in chosen), len(chosen))
            row[f"boxes_{low}-{high}px"] = len(chosen)
        out[f"{threshold:g}"] = row
    return out


def detector_boxes(
    frames: Sequence[FrameSet], pipeline: Any, thresholds: Sequence[float], tiles: str | None = None
) -> dict[str, Any]:
    """Measurement 1 (module docstring) over ``frames``, the full frame's boxes and, with
    ``tiles`` (a layout, ``"CxR"``), those of its tiles."""
    stage = pipeline.detector
    people = stage.people if stage.people is not None and VEHICLES & set(stage.people.classes) else None
    matches: list[BoxMatch] = []
    false_by_threshold = Counter()
    camera_frames = 0

    def boxes(images: dict[str, np.ndarray]) -> dict[str, Detections]:
        if people is not None:  # the vehicle boxes come from the people detector's pass
            return detect_people(people.model, people.config, images, people.device, RAW_SCORE)
        return detect(stage.model, stage.config, images, stage.device, RAW_SCORE)

    for frame_set in frames:
        images = load_images(frame_set.image_paths)
        found = boxes(images)
        if tiles is not None:
            tiled = detect_in_tiles(images, tile_layout(tiles), boxes)
            found = {name: concatenate(d, tiled[name]) for name, d in found.items()}
        camera_frames += len(images)
        step_matches, _ = match_boxes(frame_set, found, RAW_SCORE)
        matches += step_matches
        for threshold in thresholds:
            false_by_threshold[threshold] += match_boxes(frame_set, found, threshold)[1]
    table = recall_table(matches, thresholds)
    for threshold in thresholds:
        table[f"{threshold:g}"]["false_boxes_per_camera_frame"] = round(
            false_by_threshold[threshold] / camera_frames, 3
        )
    scores = np.array([m.score for m in matches])
    return {
        "boxes_from": "people detector" if people is not None else "Faster R-CNN detector",
        "labelled_boxes": len(matches),
        "camera_frames": camera_frames,
        "best_score_quantiles": {
            f"p{q}": round(float(np.percentile(scores, q)), 3) for q in (50, 75, 90, 100)
        }
        if len(scores)
        else None,
        "by_threshold": table,
    }


def _nearest(truth: DeckPose, poses: Sequence[DeckPose]) -> list[tuple[float, float]]:
    """(distance m, axis error °) of each vehicle pose of the truth's class (axis: inf when none)."""
    out = []
    for pose in poses:
        if pose.class_name != truth.class_name:
            continue
        distance = math.hypot(pose.x - truth.x, pose.y - truth.y)
        axis = math.inf
        if pose.yaw_deg is not None:
            error = abs(wrap_deg(pose.yaw_deg - truth.yaw_deg))
            axis = min(error, 180.0 - error)
        out.append((distance, axis))
    return out


WRONG_END_DEG = 90.0
"""A tracked vehicle's heading more than this off the truth's points the wrong end forward: a
confident wrong answer (where "unknown", a null heading, is allowed)."""


def tracked_errors(truth: Sequence[DeckPose], tracked: Sequence[DeckPose]) -> dict[str, tuple[float, float]]:
    """Truth vehicle id → (distance m, heading error °; inf without a heading) of its tracked
    vehicle, matched one to one within :data:`GATE_M` (Hungarian on distance)."""
    tracked = [p for p in tracked if p.class_name in VEHICLES]
    if not truth or not tracked:
        return {}
    cost = np.array([[math.hypot(p.x - t.x, p.y - t.y) for p in tracked] for t in truth])
    same = np.array([[p.class_name == t.class_name for p in tracked] for t in truth])
    out = {}
    for i, j in gated_assignment(cost, (cost <= GATE_M) & same):
        pose = tracked[j]
        heading = math.inf if pose.yaw_deg is None else abs(wrap_deg(pose.yaw_deg - truth[i].yaw_deg))
        out[truth[i].id] = (float(cost[i, j]), heading)
    return out


def first_lost_stage(
    truth: DeckPose,
    boxed: bool,
    detected: bool,
    fused: Sequence[DeckPose],
    tracked: tuple[float, float] | None,
) -> str:
    """The first stage that lost one truth vehicle time step (module docstring); a step whose
    tracked vehicle is in spec is ``in_spec`` whatever the stages before (a track coasts through a
    step without boxes)."""
    if tracked is not None and tracked[0] < SPEC_M and tracked[1] < SPEC_DEG:
        return "in_spec"
    if not boxed:
        return "unseen"
    if not detected:
        return "detector"
    near = [(d, a) for d, a in _nearest(truth, fused) if d < SPEC_M]
    if not near:
        return "placement"
    if not any(a < SPEC_DEG for _, a in near):
        return "fit"
    return "tracker"


class LabelledVehicles:
    """The pipeline's detector stage with its vehicle boxes (``last_ground``) replaced by the
    labelled boxes of ``frame_set`` (score 1); everything else is the stage's own."""

    def __init__(self, stage: Any):
        self.stage = stage
        self.frame_set: FrameSet | None = None
        self.last_ground: dict[str, Detections] = {}

    def __call__(self, images: dict[str, np.ndarray]) -> dict[str, Detections]:
        found = self.stage(images)
        self.last_ground = {}
        for camera, ground in self.stage.last_ground.items():
            kept = ground[np.array([c not in VEHICLES for c in ground.class_names], dtype=bool)]
            labelled = [b for b in (self.frame_set.boxes if self.frame_set else []) if b.camera == camera]
            labelled = [b for b in labelled if b.class_name in VEHICLES]
            self.last_ground[camera] = Detections(
                camera,
                np.concatenate([kept.boxes, np.array([b.bbox for b in labelled], float).reshape(-1, 4)]),
                np.concatenate([kept.confidence, np.ones(len(labelled))]),
                [*kept.class_names, *(b.class_name for b in labelled)],
            )
        return found

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stage, name)


def build_hrnet(people_checkpoint: Path | None) -> Any:
    """The ``hrnet`` pipeline (deck solver, seed 0), its people stage from ``people_checkpoint``
    where one is given (else the shipped ``people.pt``)."""
    return build_pipeline("hrnet", solver="deck", seed=0, people_checkpoint=people_checkpoint)


def pipeline_run(
    dataset: RenderedDataset,
    frames: Sequence[FrameSet],
    vehicle_score: float | None,
    people_checkpoint: Path | None = None,
    labelled_boxes: bool = False,
) -> dict[str, Any]:
    """Measurement 2 (module docstring) at one Faster R-CNN vehicle score (None: the people
    detector's own thresholds), or with ``labelled_boxes``."""
    pipeline = build_hrnet(people_checkpoint)
    labelled = None
    if labelled_boxes:
        labelled = pipeline.detector = LabelledVehicles(pipeline.detector)
    elif vehicle_score is not None:
        pipeline.detector.ground_score_threshold = vehicle_score
    tracker = default_tracker()
    stages: Counter[str] = Counter()
    fused_records, tracked_records = [], []
    tracked_steps = vehicle_steps = 0
    unknown_heading = 0
    wrong_end: Counter[str] = Counter()
    for frame_set in frames:
        images = load_images(frame_set.image_paths)
        if labelled is not None:
            labelled.frame_set = frame_set
        step = process_step(frame_set, dataset.camera_by_name, pipeline, tracker, images)
        matches, _ = match_boxes(
            frame_set, pipeline.detector.last_ground, 1.0 if labelled_boxes else vehicle_score or RAW_SCORE
        )
        detected = {m.asset_id for m in matches if m.score > 0}
        boxed = {m.asset_id for m in matches}
        truth = [a for a in frame_set.truth.assets if a.class_name in VEHICLES] if frame_set.truth else []
        fused = [p for p in step.estimate.poses if p.class_name in VEHICLES]
        errors = tracked_errors(truth, step.tracked.assets)
        for pose in truth:
            vehicle_steps += 1
            tracked_steps += pose.id in errors
            heading = errors.get(pose.id, (0.0, 0.0))[1]
            unknown_heading += pose.id in errors and math.isinf(heading)
            wrong_end[pose.id] += math.isfinite(heading) and heading > WRONG_END_DEG
            stages[
                first_lost_stage(pose, pose.id in boxed, pose.id in detected, fused, errors.get(pose.id))
            ] += 1
        fused_records.append(PosesRecord(frame_set.frame, frame_set.t, None, list(step.estimate.poses)))
        tracked_records.append(step.tracked)
    truth_records = [frame_set.truth for frame_set in frames if frame_set.truth is not None]
    seen = seen_in_boxes(frames)

    def vehicle_rows(records: list[PosesRecord]) -> dict[str, Any]:
        rows = evaluate_ground(truth_records, records, classes=sorted(VEHICLES), seen=seen)
        return {
            name: {
                key: row.to_json()[key]
                for key in ("frames", "within_spec_pct", "within_spec_seen_pct", "false_positives_per_frame")
            }
            for name, row in rows.items()
        }

    aircraft = frozenset(aircraft_classes())
    aircraft_truth = records_of_classes(truth_records, aircraft)
    aircraft_in_spec = None  # a clip without aircraft has no aircraft row
    if any(r.assets for r in aircraft_truth):
        result = evaluate_poses(aircraft_truth, records_of_classes(tracked_records, aircraft))
        aircraft_in_spec = round(result.overall.in_spec_pct, 1)
    return {
        "vehicle_steps": vehicle_steps,
        "first_lost_stage": {name: stages.get(name, 0) for name in STAGES},
        "tracked_share_pct": _pct(tracked_steps, vehicle_steps),
        "tracked_heading_unknown_steps": unknown_heading,
        "tracked_wrong_end_steps": sum(wrong_end.values()),
        "tracked_wrong_end_by_vehicle": {name: n for name, n in sorted(wrong_end.items()) if n},
        "fused": vehicle_rows(fused_records),
        "tracked": vehicle_rows(tracked_records),
        "aircraft_tracked_in_spec_pct": aircraft_in_spec,
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, nargs="+", required=True, help="rendered validation datasets")
    parser.add_argument("--steps", type=positive_int, default=6, help="time steps of each dataset")
    parser.add_argument("--vehicle-score", type=float, nargs="+", default=[0.3, 0.2, 0.1])
    parser.add_argument("--box-thresholds", type=float, nargs="+", default=[0.5, 0.3, 0.2, 0.1, 0.05])
    parser.add_argument("--tiles", nargs="*", default=[], help="tile layouts CxR for the box recall")
    parser.add_argument("--no-pipeline", action="store_true", help="the detector's boxes only")
    parser.add_argument(
        "--no-labelled", action="store_true", help="no pipeline run on the labelled boxes (the row labelled)"
    )
    parser.add_argument(
        "--labelled-only",
        action="store_true",
        help="the pipeline on the labelled boxes only (the row labelled)",
    )
    parser.add_argument(
        "--people-checkpoint",
        type=Path,
        help="a people detector with vehicle classes: its vehicle boxes instead of the Faster R-CNN's",
    )
    parser.add_argument("--threads", type=positive_int, default=1)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    try:
        for path in args.data:
            if not (path / "truth.jsonl").is_file() or not (path / "annotations.json").is_file():
                raise PatriotError(f"{path}: not a rendered dataset (no truth.jsonl)")
        if any(not 0.0 < s <= 1.0 for s in (*args.vehicle_score, *args.box_thresholds)):
            raise PatriotError("--vehicle-score and --box-thresholds must lie in (0, 1]")
        for layout in args.tiles:
            tile_layout(layout)  # a malformed layout is refused before any work
        if args.labelled_only and (args.no_labelled or args.no_pipeline or args.tiles):
            raise PatriotError(
                "--labelled-only runs the labelled row alone: not with --no-labelled, --no-pipeline or --tiles"
            )
        if args.people_checkpoint is not None:
            stage = build_hrnet(args.people_checkpoint).detector.people
            if not VEHICLES & set(stage.classes):
                raise PatriotError(f"--people-checkpoint {args.people_checkpoint}: no vehicle classes")
    except PatriotError as error:
        print(f"hrnet_vehicles: {error}", file=sys.stderr)
        return 2
    apply_threads(args.threads)
    result: dict[str, Any] = {"steps": args.steps, "datasets": {}}
    if args.people_checkpoint is not None:
        stage = build_hrnet(args.people_checkpoint).detector.people
        result["people_detector"] = {
            "weights": str(args.people_checkpoint),
            "classes": list(stage.classes),
            "thresholds": dict(zip(stage.classes, stage.thresholds(), strict=True)),
        }
    for path in args.data:
        dataset = RenderedDataset(path)
        frames = dataset.frames()[: args.steps]
        scenario = json.loads((path / "annotations.json").read_text())["info"]["scenario"]
        if args.labelled_only:
            labelled = pipeline_run(dataset, frames, None, args.people_checkpoint, labelled_boxes=True)
            result["datasets"][scenario] = {"pipeline": {"labelled": labelled}}
            continue
        probe = build_hrnet(args.people_checkpoint)
        result["datasets"][scenario] = {
            "detector_boxes": detector_boxes(frames, probe, args.box_thresholds),
            "tiled": {
                layout: detector_boxes(frames, probe, args.box_thresholds, layout) for layout in args.tiles
            },
            "pipeline": {}
            if args.no_pipeline
            else {
                **(
                    {"people_detector": pipeline_run(dataset, frames, None, args.people_checkpoint)}
                    if args.people_checkpoint is not None
                    else {f"{s:g}": pipeline_run(dataset, frames, s) for s in args.vehicle_score}
                ),
                **(
                    {}
                    if args.no_labelled
                    else {
                        "labelled": pipeline_run(
                            dataset, frames, None, args.people_checkpoint, labelled_boxes=True
                        )
                    }
                ),
            },
        }
    write_json(args.out, result)
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
