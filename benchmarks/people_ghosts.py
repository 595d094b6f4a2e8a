"""Ghost people from the people detector's boxes on rendered validation scenes, per person rule.

For each rendered dataset (the validation suite's renders: shadows, deck markings, wet deck, dusk,
haze, aircraft and tractors, few or no crew), every time step's frames go through the people
detector (:mod:`patriot.pipelines.people_stage`, at its own score threshold), the pipelines'
person-box cut (:func:`patriot.pipelines.ground_assets.ground_detections`) and the ground stage
(:class:`patriot.pipelines.ground_assets.GroundAssetPlacer`: the person boxes' height check as
``--height-gate`` says, foot ray, fusion across cameras, each fused person's birth evidence as
``--evidence`` says, :mod:`patriot.pipelines.person_evidence`), as the top-down pipelines place
people; the fused person poses are then tracked by the run's tracker
(:func:`patriot.pipelines.runner.default_tracker`) with each person rule: :data:`PERSON_LIFECYCLE`,
:data:`DETECTED_PERSON_LIFECYCLE`, a grid of hit rules (birth confidence 0.4–0.55 × 2–4 hits,
:data:`HIT_RULES`) and one of rules that also ask for summed birth evidence (birth confidence
0.4 or 0.5 × 3–4 hits favouring a person or 2 hits and 1–3 nats, :data:`EVIDENCE_RULES`). A ghost is a reported person track that
matches no truth person (one-to-one, Hungarian on planar distance within the evaluation's 5 m gate,
:func:`patriot.evaluation.matching.match_frame`). Each dataset also counts, per bin of a person's
expected height, the camera frames that view a truth person and those with a person box near him:
the detector's recall as the birth evidence models a miss (``person_views``). ``--boxes-cache``
keeps the detector's boxes per dataset so that a rerun scores the rules without the detector.
Writes JSON atomically to ``--out``.

    PYTHONPATH=src .venv/bin/python benchmarks/people_ghosts.py --threads 1 --data DIR [DIR ...] \
        --boxes-cache /tmp/people-boxes
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch
from people_tiles import REPO, shipped_stage_and_datasets

from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from patriot.evaluation.matching import match_frame
from patriot.geometry.person_height import PersonHeightGate
from patriot.io import write_json
from patriot.pipelines.ground_assets import (
    PERSON_CLASS,
    GroundAssetPlacer,
    GroundConfig,
    boxes_from_detections,
    ground_detections,
)
from patriot.pipelines.person_evidence import PersonEvidenceConfig, box_near, camera_views
from patriot.pipelines.runner import default_tracker, load_images
from patriot.records import DeckPose, Detections
from patriot.tracking.lifecycle import DETECTED_PERSON_LIFECYCLE, PERSON_LIFECYCLE, Lifecycle

GATE_M = 5.0  # the evaluation's matching gate
HIT_RULES: tuple[Lifecycle, ...] = (
    PERSON_LIFECYCLE,
    *(
        replace(PERSON_LIFECYCLE, birth_confidence=c, confirm_hits=n)
        for c in (0.4, 0.45, 0.5, 0.55)
        for n in (2, 3, 4)
    ),
)
# rules by birth evidence (patriot.pipelines.person_evidence): hits that favour a person, or two
# hits and the nats of the last 5 steps
EVIDENCE_RULES: tuple[Lifecycle, ...] = tuple(
    replace(PERSON_LIFECYCLE, birth_confidence=c, confirm_hits=n, confirm_evidence=e, evidence_hits=2)
    for c in (0.4, 0.5)
    for n in (3, 4)
    for e in (1.0, 1.5, 2.0, 3.0)
)
RULES: tuple[Lifecycle, ...] = tuple(
    replace(PERSON_LIFECYCLE, birth_confidence=c, confirm_hits=n, confirm_evidence=e)
    for c in (0.4, 0.5)
    for n in (1, 2, 3)
    for e in (0.5, 1.0, 1.5, 2.0, 3.0)
)
RULES: tuple[Lifecycle, ...] = tuple(
    dict.fromkeys((PERSON_LIFECYCLE, DETECTED_PERSON_LIFECYCLE, *HIT_RULES, *EVIDENCE_RULES))
)
HEIGHT_BINS_PX = (0.0, 6.0, 10.0, 15.0, 20.0, 40.0, float("inf"))  # a person's expected height in a camera


def rule_key(rule: Lifecycle) -> dict:
    """A person rule as JSON: birth confidence, hits, window and the evidence asked (None: none)."""
    return {
        "birth_confidence": rule.birth_confidence,
        "confirm_hits": rule.confirm_hits,
        "confirm_window": rule.confirm_window,
        "confirm_evidence": rule.confirm_evidence,
        "evidence_hits": rule.evidence_hits if rule.confirm_evidence is not None else None,
    }


def evidence_config(choice: str) -> PersonEvidenceConfig | None:
    """The ground stage's birth evidence: ``default`` (as it ships), ``scores`` (the boxes'
    log-odds alone: a miss costs nothing) or ``off`` (none: the rules fall back to the fused
    confidence's log-odds)."""
    if choice == "off":
        return None
    if choice == "scores":
        return replace(PersonEvidenceConfig(), detection_probability=1e-12)
    return PersonEvidenceConfig()


def view_counts(dataset: RenderedDataset, frames: list[dict[str, Detections]]) -> list[dict]:
    """The people detector's recall as the birth evidence models it: per bin of expected height
    (:data:`HEIGHT_BINS_PX`), the camera frames in which a truth person is viewed in the sense of
    :func:`patriot.pipelines.person_evidence.camera_views` (height bin aside) and those of them with
    a person box near him (:func:`~patriot.pipelines.person_evidence.box_near`)."""
    config = replace(PersonEvidenceConfig(), min_height_px=1e-6)
    viewed = np.zeros(len(HEIGHT_BINS_PX) - 1, int)
    near = np.zeros_like(viewed)
    for frame_set, found in zip(dataset.frames(), frames, strict=True):
        crew = [a for a in frame_set.truth.assets if a.class_name == PERSON_CLASS]
        if not crew:
            continue
        xy = np.array([[a.x, a.y] for a in crew])
        for name, camera in dataset.camera_by_name.items():
            boxes = found.get(name)
            person = (
                np.zeros((0, 4))
                if boxes is None
                else boxes.boxes[np.array(boxes.class_names) == PERSON_CLASS]
            )
            for view in camera_views(camera, xy, config):
                if not view.viewed:
                    continue
                b = int(np.searchsorted(HEIGHT_BINS_PX, view.height_px, side="right")) - 1
                viewed[b] += 1
                near[b] += box_near(person, view, config.near_heights)
    return [
        {"height_px": f"{lo:g}-{hi:g}", "viewed": int(v), "box_near": int(n)}
        for lo, hi, v, n in zip(HEIGHT_BINS_PX[:-1], HEIGHT_BINS_PX[1:], viewed, near, strict=True)
    ]


def height_gate_config(choice: str) -> GroundConfig:
    """The ground stage's settings with the person height check ``choice``: ``default`` (as the
    stage ships), ``on`` (:class:`PersonHeightGate` at its defaults) or ``off``."""
    if choice == "default":
        return GroundConfig()
    return replace(GroundConfig(), person_height=PersonHeightGate() if choice == "on" else None)


def detected_boxes(dataset: RenderedDataset, stage, cache: Path | None = None) -> list[dict[str, Detections]]:
    """Per time step: the people detector's boxes per camera (camera → :class:`Detections`).

    With ``cache`` (a directory), the boxes are read from ``<cache>/<dataset name>.json`` when it
    was written by the same weights at the same score threshold, else computed and written there
    (atomically): the rules are compared on the same boxes without running the detector again."""
    key = {"weights": stage.weights, "score_threshold": stage.score_threshold}
    path = None if cache is None else cache / f"{dataset.root.name}.json"
    if path is not None and path.is_file():
        saved = json.loads(path.read_text())
        if saved.get("key") == key and len(saved["frames"]) == len(dataset):
            return [
                {
                    name: Detections(name, np.array(d["boxes"]), np.array(d["confidence"]), d["class_names"])
                    for name, d in frame.items()
                }
                for frame in saved["frames"]
            ]
    frames = [stage(load_images(frame_set.image_paths)) for frame_set in dataset.frames()]
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        rows = [
            {
                name: {
                    "boxes": d.boxes.tolist(),
                    "confidence": d.confidence.tolist(),
                    "class_names": list(d.class_names),
                }
                for name, d in frame.items()
            }
            for frame in frames
        ]
        write_json(path, {"key": key, "frames": rows})
    return frames


def placed_people(
    dataset: RenderedDataset, frames: list[dict[str, Detections]], placer: GroundAssetPlacer
) -> list[tuple[float, list[DeckPose]]]:
    """Per time step: (t [s], the fused person poses placed from the people detector's boxes)."""
    steps = []
    for frame_set, found in zip(dataset.frames(), frames, strict=True):
        boxes = boxes_from_detections({name: ground_detections(d) for name, d in found.items()})
        fused, _ = placer(boxes, dataset.camera_by_name)
        people = [p for p in fused if p.class_name == PERSON_CLASS]
        for index, pose in enumerate(people):
            pose.id = f"D{index}"
        steps.append((frame_set.t, people))
    return steps


def ghosts(dataset: RenderedDataset, steps: list[tuple[float, list[DeckPose]]], rule: Lifecycle) -> dict:
    """Ghost people a step and the most in one step with ``rule`` as the person lifecycle."""
    tracker = default_tracker()
    tracker.config.lifecycles = {**tracker.config.lifecycles, "person": rule}
    counts = []
    for frame_set, (t, people) in zip(dataset.frames(), steps, strict=True):
        reported = [p for p in tracker.update(t, copy.deepcopy(people)) if p.class_name == PERSON_CLASS]
        crew = [a for a in frame_set.truth.assets if a.class_name == PERSON_CLASS]
        counts.append(len(reported) - len(match_frame(crew, reported, GATE_M)))
    return {"ghosts": sum(counts), "most_in_a_step": max(counts, default=0)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, nargs="+", required=True, help="rendered validation datasets")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks/results/people_ghosts.json")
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
        help="the fused people's birth evidence: as the ground stage ships, the boxes' log-odds alone, or none",
    )
    parser.add_argument(
        "--boxes-cache",
        type=Path,
        help="a directory keeping the people detector's boxes per dataset, reused when it holds them",
    )
    parser.add_argument(
        "--append",
        action="store_true",
        help="add these datasets to those already in --out (a dataset of the same name is replaced)",
    )
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        stage, datasets = shipped_stage_and_datasets(args.device, args.data)
    except PatriotError as error:
        print(f"benchmarks/people_ghosts.py: {error}", file=sys.stderr)
        return 2
    placer = GroundAssetPlacer(
        replace(height_gate_config(args.height_gate), person_evidence=evidence_config(args.evidence))
    )
    rows = []
    if args.append and args.out.is_file():
        names = {path.name for path in args.data}
        rows = [row for row in json.loads(args.out.read_text())["datasets"] if row["dataset"] not in names]
    start = time.perf_counter()
    for dataset in datasets:
        frames = detected_boxes(dataset, stage, args.boxes_cache)
        steps = placed_people(dataset, frames, placer)
        first = dataset.frames()[0]
        row = {
            "dataset": dataset.root.name,
            "time_steps": len(dataset),
            "cameras": len(dataset.camera_by_name),
            "image_size": list(load_images({"c": next(iter(first.image_paths.values()))})["c"].shape[1::-1]),
            "crew": len([a for a in first.truth.assets if a.class_name == PERSON_CLASS]),
            "fused_people_per_step": round(sum(len(p) for _, p in steps) / max(len(steps), 1), 2),
            "person_views": view_counts(dataset, frames),
            "rules": [{**rule_key(rule), **ghosts(dataset, steps, rule)} for rule in RULES],
        }
        rows.append(row)
        print(json.dumps({k: v for k, v in row.items() if k != "rules"}), flush=True)
    overall = []
    for rule in RULES:
        key = rule_key(rule)
        scored = [
            (r["time_steps"], g["ghosts"])
            for r in rows
            for g in r["rules"]
            if {k: g.get(k) for k in key} == key
        ]
        steps_scored = sum(n for n, _ in scored)
        overall.append(
            {
                **key,
                "ghosts_per_step": round(sum(g for _, g in scored) / max(steps_scored, 1), 4),
                "time_steps": steps_scored,
            }
        )
    views = {}
    for r in rows:
        for b in r.get("person_views", []):
            seen = views.setdefault(b["height_px"], {"height_px": b["height_px"], "viewed": 0, "box_near": 0})
            seen["viewed"] += b["viewed"]
            seen["box_near"] += b["box_near"]
    result = {
        "machine": {"cpus": os.cpu_count(), "threads": args.threads, "device": args.device},
        "people_score_threshold": stage.score_threshold,
        "person_height_gate": None
        if placer.config.person_height is None
        else asdict(placer.config.person_height),
        "person_evidence": None
        if placer.config.person_evidence is None
        else asdict(placer.config.person_evidence),
        "seconds_last_run": round(time.perf_counter() - start, 1),
        "detector_boxes": "computed" if args.boxes_cache is None else "from --boxes-cache where kept there",
        "person_views": list(views.values()),
        "datasets": rows,
        "overall": overall,
    }
    for row in overall:
        print(json.dumps(row), flush=True)
    write_json(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
