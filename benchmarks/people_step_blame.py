"""Where the people's time steps are lost, and the person birth rule for the people detector's
boxes: every truth person-step of the validation datasets whose reported track is not within 1 m,
put on the first stage that lost it, for each rule of a grid.

The ``hrnet`` pipeline (outline off, person boxes from the people detector) tracks each rendered
dataset once with the run's tracker (:func:`patriot.pipelines.runner.default_tracker`), keeping per
time step the people detector's boxes per camera and the estimate handed to the tracker. The
estimates are then tracked again with each person rule (:class:`patriot.tracking.lifecycle.
Lifecycle`: birth confidence × hits to confirm within 5 steps): :data:`PERSON_LIFECYCLE`, the rule
the run uses for the people detector (:func:`~patriot.pipelines.runner.person_lifecycle`), a grid
of hit rules and the rules that also ask for summed birth evidence
(:data:`people_ghosts.EVIDENCE_RULES`, :mod:`patriot.pipelines.person_evidence`). With
``--boxes-cache`` the people are placed from the people detector's boxes alone through the ground
stage, as the pipeline places them (the boxes kept in that directory for the next run,
:func:`people_ghosts.detected_boxes`): the same person poses at a fraction of the time.
Each truth person-step (a person of the truth record, deck metres) gets one cause, the first that
applies:

- ``within_1m``: the reported track matched to it (Hungarian on planar distance, 5 m gate, as
  :func:`patriot.evaluation.ground_metrics.evaluate_ground` matches) is within 1 m: not lost;
- ``not_in_view``: no camera has a labelled box of the person;
- ``not_detected``: no people-detector box matches a labelled box of the person in any camera
  that sees it (one-to-one, IoU ≥ ``--iou``, :func:`people_tiles.match_boxes`);
- ``placement``: detected, but no fused person pose within 1 m (foot ray, fusion);
- ``birth_rule``: a fused pose within 1 m, no reported track on the person, a tentative track
  within 1 m (born, not yet confirmed);
- ``no_track``: a fused pose within 1 m and no track on it (its confidence under the birth
  confidence, or a tentative track deleted);
- ``track_coasting``: a fused pose within 1 m, the nearest live track coasting (predicted);
- ``track_off``: a fused pose within 1 m, the reported track measured this step but > 1 m off
  (filter lag, association to another detection).

Ghosts (unmatched reported people a step), ID switches and the median error are the people row of
:func:`~patriot.evaluation.ground_metrics.evaluate_ground`. The chosen rule (:func:`choose`) holds
ghosts to ``--max-ghosts`` a step on every dataset and on the validation suite's renders
(``--suite-ghosts``, ``benchmarks/people_ghosts.py``: seven cameras, the suite's false boxes), adds
no ID switch and has the most person-steps within 1 m. Each dataset also reports the people detector's false boxes (matching no labelled person
at IoU 0.1) per camera frame. Writes JSON atomically to ``--out``.

    PYTHONPATH=src .venv/bin/python benchmarks/people_step_blame.py --threads 1 \
        --data RENDERED_VAL_CREW_TOW_BOW RENDERED_VAL_CREW_WAIST \
        --scenario src/patriot/synth/scenarios/validation/val_crew_tow_bow.json \
        benchmarks/scenarios/val-crew-waist.json

(each dataset ``patriot render SCENARIO --out DIR --cameras pano_1 pano_2 fixed_fwd``, full size;
add ``--boxes-cache DIR --suite-ghosts GHOSTS_JSON`` to score the evidence rules). Without
``--boxes-cache`` the whole pipeline runs (its aircraft hide the people behind them in the birth
evidence; ``--aircraft-occluders off`` leaves them out) into
``people_step_blame_pipeline.json`` and ``people_step_blame_pipeline_no_aircraft_occluders.json``.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import sys
from collections import Counter
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
from people_ghosts import (
    EVIDENCE_RULES,
    detected_boxes,
    evidence_config,
    height_gate_config,
    rule_key,
    view_counts,
)
from people_tiles import REPO, match_boxes, shipped_stage_and_datasets

from patriot.data.rendered import FrameSet, RenderedDataset
from patriot.errors import PatriotError
from patriot.evaluation.ground_metrics import evaluate_ground, seen_in_boxes
from patriot.evaluation.matching import match_frame
from patriot.io import write_json
from patriot.pipelines.base import FrameEstimate
from patriot.pipelines.ground_assets import GroundAssetPlacer, boxes_from_detections, ground_detections
from patriot.pipelines.people_stage import PeopleStage
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import default_tracker, person_lifecycle, process_step
from patriot.records import DeckPose, Detections, PosesRecord
from patriot.tracking.lifecycle import DETECTED_PERSON_LIFECYCLE, PERSON_LIFECYCLE, Lifecycle

CAUSES = (
    "within_1m",
    "not_in_view",
    "not_detected",
    "placement",
    "birth_rule",
    "no_track",
    "track_coasting",
    "track_off",
)
SPEC_M = 1.0  # the people target: within 1 m
GATE_M = 5.0  # the evaluation's matching gate
IOU_FALSE_BOX = 0.1  # a people box overlapping no labelled person this much is a false box


@dataclass
class RecordingPeopleStage:
    """The pipeline's people stage, keeping each call's boxes (camera → :class:`Detections`)."""

    stage: PeopleStage
    last: dict[str, Detections] | None = None

    def __getattr__(self, name: str):
        return getattr(self.stage, name)

    def __call__(self, images: dict[str, np.ndarray]) -> dict[str, Detections]:
        self.last = self.stage(images)
        return self.last


@dataclass
class StepView:
    """One time step as the stages saw it: the people boxes per camera, the fused person poses,
    every live person track (tentative ones too) and the reported person tracks."""

    boxes: dict[str, Detections]
    fused: list[DeckPose]
    live: list[DeckPose]
    live_states: list[str]
    reported: list[DeckPose]


def persons(poses: list[DeckPose]) -> list[DeckPose]:
    return [p for p in poses if p.class_name == "person"]


def nearest(truth: DeckPose, poses: list[DeckPose]) -> tuple[int, float]:
    """Index of the pose nearest ``truth`` on the deck and its planar distance [m] (−1, inf: none)."""
    if not poses:
        return -1, float("inf")
    d = [float(np.hypot(p.x - truth.x, p.y - truth.y)) for p in poses]
    index = int(np.argmin(d))
    return index, d[index]


def matched_distance(truth: list[DeckPose], estimates: list[DeckPose]) -> dict[int, tuple[int, float]]:
    """Truth index → (estimate index, planar distance [m]) as the evaluation matches a frame."""
    out = {}
    for ti, ei in match_frame(truth, estimates, GATE_M):
        out[ti] = (ei, float(np.hypot(truth[ti].x - estimates[ei].x, truth[ti].y - estimates[ei].y)))
    return out


def detected_in_any_camera(asset_id: str, frame_set, boxes: dict[str, Detections], iou: float) -> bool:
    """Whether a people-detector box matches the person's labelled box in some camera."""
    for camera, found in boxes.items():
        people = [b for b in frame_set.boxes if b.camera == camera and b.class_name == "person"]
        if not any(b.asset_id == asset_id for b in people):
            continue
        truth = np.array([b.bbox for b in people], float).reshape(-1, 4)
        hit, _ = match_boxes(truth, found.boxes, iou)
        if any(ok for b, ok in zip(people, hit, strict=True) if b.asset_id == asset_id):
            return True
    return False


def blame_step(frame_set, view: StepView, iou: float) -> list[dict[str, object]]:
    """One cause per truth person of ``frame_set`` (module docstring)."""
    truth = persons(frame_set.truth.assets)
    reported = matched_distance(truth, view.reported)
    seen = {b.asset_id for b in frame_set.boxes}
    rows = []
    for index, person in enumerate(truth):
        error = reported.get(index, (-1, float("inf")))[1]
        fused_at, fused_m = nearest(person, view.fused)
        tentative = [p for p, s in zip(view.live, view.live_states, strict=True) if s == "tentative"]
        coasting = [p for p, s in zip(view.live, view.live_states, strict=True) if s == "coasting"]
        if error <= SPEC_M:
            cause = "within_1m"
        elif person.id not in seen:
            cause = "not_in_view"
        elif not detected_in_any_camera(person.id, frame_set, view.boxes, iou):
            cause = "not_detected"
        elif fused_m > SPEC_M:
            cause = "placement"
        elif index not in reported and nearest(person, tentative)[1] <= SPEC_M:
            cause = "birth_rule"
        elif index not in reported and nearest(person, view.live)[1] > GATE_M:
            cause = "no_track"
        elif nearest(person, coasting)[1] <= nearest(person, view.live)[1] + 1e-9 and coasting:
            cause = "track_coasting"
        elif index not in reported:
            cause = "no_track"
        else:
            cause = "track_off"
        rows.append(
            {
                "frame": frame_set.frame,
                "person": person.id,
                "cause": cause,
                "reported_error_m": None if not np.isfinite(error) else round(error, 3),
                "fused_error_m": None if not np.isfinite(fused_m) else round(fused_m, 3),
                "fused_confidence": None
                if fused_at < 0
                else round(float(view.fused[fused_at].confidence), 3),
            }
        )
    return rows


def restricted(dataset: RenderedDataset, cameras: list[str] | None) -> RenderedDataset:
    """``dataset`` with only ``cameras`` (None: all); an unknown name is a one-line error."""
    if not cameras:
        return dataset
    unknown = sorted(set(cameras) - set(dataset.camera_by_name))
    if unknown:
        raise PatriotError(f"{dataset.root}: no camera {', '.join(unknown)}")
    dataset.cameras = [c for c in dataset.cameras if c.name in cameras]
    dataset.camera_by_name = {c.name: c for c in dataset.cameras}
    for frame_set in dataset.frames():
        frame_set.image_paths = {k: v for k, v in frame_set.image_paths.items() if k in cameras}
        frame_set.boxes = [b for b in frame_set.boxes if b.camera in cameras]
        frame_set.keypoints = [k for k in frame_set.keypoints if k.camera in cameras]
    return dataset


@dataclass
class RecordedStep:
    """One time step of the pipeline: its frame set, the people boxes per camera and the estimate
    handed to the tracker."""

    frame_set: FrameSet
    boxes: dict[str, Detections]
    estimate: FrameEstimate


def record(
    dataset: RenderedDataset, device: str, height_gate: str = "default", aircraft_occlude: bool = True
) -> tuple[list[RecordedStep], Lifecycle, float]:
    """Run the ``hrnet`` pipeline (outline off; the person boxes' height check as ``height_gate``
    says, :func:`people_ghosts.height_gate_config`) over ``dataset`` with the run's tracker, keeping
    every step's people boxes and estimate → (the steps, the person rule the run uses, the people
    detector's boxes that match no labelled person per camera frame). ``aircraft_occlude``: the
    birth evidence's aircraft occluders (:class:`~patriot.pipelines.person_evidence.
    PersonEvidenceConfig`) on or off."""
    pipeline = build_pipeline("hrnet", outline=False, device=device, share_detections=False)
    if pipeline.detector.people is None:
        raise PatriotError("no people.pt in the weights directory")
    config = height_gate_config(height_gate)
    if config.person_evidence is not None:
        config = replace(
            config, person_evidence=replace(config.person_evidence, aircraft_occlude=aircraft_occlude)
        )
    pipeline.ground.config = config
    recorder = RecordingPeopleStage(pipeline.detector.people)
    pipeline.detector.people = recorder
    tracker = default_tracker(pipeline)
    steps, unmatched, camera_frames = [], 0, 0
    for frame_set in dataset.frames():
        step = process_step(frame_set, dataset.camera_by_name, pipeline, tracker)
        boxes = recorder.last or {}
        steps.append(RecordedStep(frame_set, boxes, copy.deepcopy(step.estimate)))
        for camera, found in boxes.items():
            truth = [b.bbox for b in frame_set.boxes if b.camera == camera and b.class_name == "person"]
            hit, _ = match_boxes(np.array(truth, float).reshape(-1, 4), found.boxes, IOU_FALSE_BOX)
            unmatched += len(found.boxes) - int(hit.sum())
            camera_frames += 1
    return steps, person_lifecycle(pipeline), unmatched / max(camera_frames, 1)


def record_from_boxes(
    dataset: RenderedDataset, device: str, height_gate: str, evidence: str, cache: Path
) -> tuple[list[RecordedStep], Lifecycle, float]:
    """As :func:`record`, the people's part only: the people detector's boxes (kept in, or read
    from, ``cache``: :func:`people_ghosts.detected_boxes`) through the ground stage as the
    pipeline places them (the height check as ``height_gate``, the birth evidence as ``evidence``
    says, :func:`people_ghosts.evidence_config`). The pipeline's person poses are these; its
    aircraft and vehicles, left out, never meet a person track (the tracker associates a kind with
    its own)."""
    stage, _ = shipped_stage_and_datasets(device, [])
    placer = GroundAssetPlacer(
        replace(height_gate_config(height_gate), person_evidence=evidence_config(evidence))
    )
    frames = detected_boxes(dataset, stage, cache)
    steps, unmatched, camera_frames = [], 0, 0
    for frame_set, boxes in zip(dataset.frames(), frames, strict=True):
        boxes = {name: found for name, found in boxes.items() if name in dataset.camera_by_name}
        ground = boxes_from_detections({name: ground_detections(found) for name, found in boxes.items()})
        fused, kept = placer(ground, dataset.camera_by_name)
        people = [p for p in fused if p.class_name == "person"]
        for index, pose in enumerate(people):
            pose.id = f"D{index}"
        estimate = FrameEstimate(frame_set.frame, frame_set.t, people, kept)
        steps.append(RecordedStep(frame_set, boxes, estimate))
        for camera, found in boxes.items():
            truth = [b.bbox for b in frame_set.boxes if b.camera == camera and b.class_name == "person"]
            hit, _ = match_boxes(np.array(truth, float).reshape(-1, 4), found.boxes, IOU_FALSE_BOX)
            unmatched += len(found.boxes) - int(hit.sum())
            camera_frames += 1
    VIEWS[dataset.root.name] = view_counts(dataset, frames)
    return steps, DETECTED_PERSON_LIFECYCLE, unmatched / max(camera_frames, 1)


VIEWS: dict[str, list[dict]] = {}  # dataset name → people_ghosts.view_counts of its cached boxes


def replay(steps: list[RecordedStep], rule: Lifecycle, iou: float) -> dict[str, object]:
    """Track the recorded estimates with ``rule`` as the person lifecycle and blame every
    person-step (module docstring). The pipeline's estimates do not depend on the person rule
    (the tracker's hints to the pipeline are aircraft predictions), so a replay is the run."""
    tracker = default_tracker()
    tracker.config.lifecycles = {**tracker.config.lifecycles, "person": rule}
    rows, tracked = [], []
    for recorded in steps:
        estimate = copy.deepcopy(recorded.estimate)
        reported = tracker.update(estimate.t, estimate.poses, estimate.unsolved)
        tracked.append(PosesRecord(estimate.frame, estimate.t, None, reported))
        live = [t for t in tracker.tracks if t.class_name == "person"]
        view = StepView(
            boxes=recorded.boxes,
            fused=persons(estimate.poses),
            live=[t.to_pose() for t in live],
            live_states=[t.state for t in live],
            reported=persons(reported),
        )
        rows.extend(blame_step(recorded.frame_set, view, iou))
    frames = [r.frame_set for r in steps]
    truth = [PosesRecord(f.frame, f.t, None, f.truth.assets) for f in frames]
    person = evaluate_ground(truth, tracked, seen=seen_in_boxes(frames))["person"]
    counts = Counter(r["cause"] for r in rows)
    per_person: dict[str, Counter] = {}
    for r in rows:
        per_person.setdefault(str(r["person"]), Counter())[str(r["cause"])] += 1
    return {
        "person_rule": rule_key(rule),
        "person_steps": len(rows),
        "causes": {cause: counts.get(cause, 0) for cause in CAUSES},
        "causes_pct": {cause: round(100.0 * counts.get(cause, 0) / max(len(rows), 1), 1) for cause in CAUSES},
        "per_person": {pid: dict(sorted(c.items())) for pid, c in sorted(per_person.items())},
        "person_row": person.to_json(),
        "steps": rows,
    }


def lost(rows: list[dict[str, object]]) -> list[dict[str, object]]:
    """The person-steps not within 1 m."""
    return [r for r in rows if r["cause"] != "within_1m"]


BIRTH_CONFIDENCES = (0.4, 0.45, 0.5, 0.55, 0.6)
CONFIRM_HITS = (2, 3, 4, 5)


def summary(run: dict[str, object]) -> dict[str, object]:
    row = run["person_row"]
    return {
        **run["person_rule"],
        "within_1m_pct": row["within_spec_pct"],
        "distance_median_m": row["distance_median_m"],
        "ghosts_per_step": row["false_positives_per_frame"],
        "id_switches": row["id_switches"],
        "causes": run["causes"],
    }


def choose(
    grid: list[dict[str, object]],
    reference: dict[str, object],
    max_ghosts: float,
    suite_ghosts: dict[tuple, float] | None = None,
    stream_ghosts: dict[tuple, float] | None = None,
    in_use: dict | None = None,
) -> dict | None:
    """The rule that keeps every dataset's ghosts to ``max_ghosts`` a step (and, given
    ``suite_ghosts``, :func:`suite_key` → ghosts a step of ``benchmarks/people_ghosts.py`` on the
    validation suite's renders, those to ``max_ghosts`` too; a rule it lacks does not pass; the same
    for ``stream_ghosts``, ``benchmarks/person_evidence_streams.py`` on the validation ghost
    streams, whose false boxes are far denser than the detector's, there to ``max_ghosts`` or to
    those of the rule ``in_use`` by its hits alone (its birth confidence and hits, no evidence),
    whichever is more) and its
    ID switches to ``reference``'s (:data:`PERSON_LIFECYCLE`), with the most person-steps within 1 m
    over the datasets; ties go to more hits, then the higher birth confidence, then the more
    evidence asked (the stricter rule)."""

    def suite_ok(g) -> bool:
        for table in (suite_ghosts, stream_ghosts):
            if table is None:
                continue
            bar = max_ghosts
            if table is stream_ghosts and in_use is not None:  # no worse than the in-use hits alone
                by_hits = {**in_use, "confirm_evidence": None, "evidence_hits": None}
                bar = max(bar, table.get(suite_key(by_hits), 0.0))
            if table.get(suite_key(g), math.inf) > bar:
                return False
        return True

    passing = [
        g
        for g in grid
        if suite_ok(g)
        and all(
            d["ghosts_per_step"] <= max_ghosts and d["id_switches"] <= u["id_switches"]
            for d, u in zip(g["datasets"], reference["datasets"], strict=True)
        )
    ]
    return max(
        passing,
        key=lambda g: (
            g["within_1m_steps"],
            g["confirm_hits"],
            g["birth_confidence"],
            g["confirm_evidence"] is not None,
            g["confirm_evidence"] or 0.0,
        ),
        default=None,
    )


def suite_key(rule: dict) -> tuple:
    """A rule's key in the ghost benchmark's ``overall`` rows (a row without ``confirm_evidence``
    asks for none)."""
    return (
        round(rule["birth_confidence"], 3),
        rule["confirm_hits"],
        rule.get("confirm_window", 5),
        rule.get("confirm_evidence"),
        rule.get("evidence_hits"),
    )


def shown_path(path: Path) -> str:
    """``path`` relative to the repository when inside it, else absolute."""
    path = path.resolve()
    return str(path.relative_to(REPO)) if path.is_relative_to(REPO) else str(path)


def gate_json(choice: str) -> dict | None:
    """The person height check in force under ``choice``, as JSON (None: none)."""
    gate = height_gate_config(choice).person_height
    return None if gate is None else asdict(gate)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--data", type=Path, nargs="+", required=True, help="rendered validation datasets (each a directory)"
    )
    parser.add_argument(
        "--scenario",
        type=Path,
        nargs="*",
        default=[],
        help="the scenarios they were rendered from (for the JSON)",
    )
    parser.add_argument("--cameras", help="comma-separated camera names (default: all of each dataset's)")
    parser.add_argument("--max-ghosts", type=float, default=0.05, help="ghost people a step (default 0.05)")
    parser.add_argument(
        "--suite-ghosts",
        type=Path,
        default=REPO / "benchmarks/results/people_ghosts.json",
        help="benchmarks/people_ghosts.py's result: a rule must hold ghosts there too (default: the committed one)",
    )
    parser.add_argument(
        "--aircraft-occluders",
        choices=("on", "off"),
        default="on",
        help="without --boxes-cache: whether the aircraft hide the people behind them in the birth "
        "evidence (default on, as the pipeline runs)",
    )
    parser.add_argument("--iou", type=float, default=0.3, help="IoU a detection needs (default 0.3)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks/results/people_step_blame.json")
    parser.add_argument(
        "--height-gate",
        choices=("default", "on", "off"),
        default="default",
        help="the person boxes' height check: the ground stage's default, PersonHeightGate(), or none",
    )
    parser.add_argument(
        "--evidence",
        choices=("default", "scores", "off"),
        default="default",
        help="with --boxes-cache, the fused people's birth evidence (benchmarks/people_ghosts.py --evidence)",
    )
    parser.add_argument(
        "--boxes-cache",
        type=Path,
        help="place the people from the people detector's boxes alone, kept in this directory "
        "(benchmarks/people_ghosts.py --boxes-cache), instead of running the whole pipeline",
    )
    parser.add_argument(
        "--stream-ghosts",
        type=Path,
        default=REPO / "benchmarks/results/person_evidence_streams.json",
        help="benchmarks/person_evidence_streams.py's result: a rule must hold ghosts there too "
        "(default: the committed one; ignored when absent)",
    )
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.scenario and len(args.scenario) != len(args.data):
        print("benchmarks/people_step_blame.py: give one --scenario per --data", file=sys.stderr)
        return 2
    try:
        cameras = args.cameras.split(",") if args.cameras else None
        datasets = [restricted(RenderedDataset(path), cameras) for path in args.data]
        made = [
            record(dataset, args.device, args.height_gate, args.aircraft_occluders == "on")
            if args.boxes_cache is None
            else record_from_boxes(dataset, args.device, args.height_gate, args.evidence, args.boxes_cache)
            for dataset in datasets
        ]
    except PatriotError as error:
        print(f"benchmarks/people_step_blame.py: {error}", file=sys.stderr)
        return 2
    recorded = [m[0] for m in made]
    rule_in_use = made[0][1]
    hit_grid = [
        replace(PERSON_LIFECYCLE, birth_confidence=c, confirm_hits=n)
        for c in BIRTH_CONFIDENCES
        for n in CONFIRM_HITS
    ]
    rules = [PERSON_LIFECYCLE, rule_in_use, *hit_grid, *EVIDENCE_RULES]
    grid, details = [], []
    for rule in rules:
        runs = [replay(steps, rule, args.iou) for steps in recorded]
        details.append(runs)
        rows = [summary(r) for r in runs]
        grid.append(
            {
                **rule_key(rule),
                "within_1m_steps": sum(r["causes"]["within_1m"] for r in runs),
                "person_steps": sum(r["person_steps"] for r in runs),
                "datasets": rows,
            }
        )
        print(json.dumps({k: v for k, v in grid[-1].items() if k != "datasets"}), flush=True)
    before, in_use = grid[0], grid[1]
    suite = None
    if args.suite_ghosts.is_file():
        rows = json.loads(args.suite_ghosts.read_text())["overall"]
        suite = {suite_key(r): r["ghosts_per_step"] for r in rows}
    streams = None
    if args.stream_ghosts.is_file():
        rows = json.loads(args.stream_ghosts.read_text())["rows"]
        streams = {suite_key(r): r["ghosts_per_step"] for r in rows}
    chosen = choose(grid[2:], before, args.max_ghosts, suite, streams, in_use)
    result = {
        "machine": {"cpus": os.cpu_count(), "threads": args.threads, "device": args.device},
        "pipeline": "hrnet, outline off, people detector boxes"
        if args.boxes_cache is None
        else "the people detector's boxes through the ground stage (the hrnet pipeline's people)",
        "person_height_gate": gate_json(args.height_gate),
        "person_evidence": None
        if args.boxes_cache is None or evidence_config(args.evidence) is None
        else asdict(evidence_config(args.evidence)),
        "aircraft_occluders": None if args.boxes_cache is not None else args.aircraft_occluders,
        "datasets": [
            {
                "scenario": str(s.resolve().relative_to(REPO)) if s else None,
                "time_steps": len(d),
                "cameras": sorted(d.camera_by_name),
                "resolution": "1920x1080",
                "people_detector_false_boxes_per_camera_frame": round(m[2], 3),
                "person_views": VIEWS.get(d.root.name),
            }
            for s, d, m in zip(args.scenario or [None] * len(datasets), datasets, made, strict=True)
        ],
        "max_ghosts_per_step": args.max_ghosts,
        "suite_ghosts": None if suite is None else shown_path(args.suite_ghosts),
        "stream_ghosts": None if streams is None else shown_path(args.stream_ghosts),
        "other_person_boxes_rule": before,
        "in_use": in_use,
        "chosen": chosen,
        "grid": grid[2:],
        "other_person_boxes_rule_lost_steps": [lost(r["steps"]) for r in details[0]],
        "in_use_lost_steps": [lost(r["steps"]) for r in details[1]],
    }
    write_json(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
