"""Ghost people from the people detector's boxes on rendered validation scenes, per person rule.

For each rendered dataset (the validation suite's renders: shadows, deck markings, wet deck, dusk,
haze, aircraft and tractors, few or no crew), every time step's frames go through the people
detector (:mod:`patriot.pipelines.people_stage`, at its own score threshold), the pipelines'
person-box cut (:func:`patriot.pipelines.ground_assets.ground_detections`) and the ground stage
(:class:`patriot.pipelines.ground_assets.GroundAssetPlacer`: the person boxes' height check as
``--height-gate`` says, foot ray, fusion across cameras), as
the top-down pipelines place people; the fused person poses are then tracked by the run's tracker
(:func:`patriot.pipelines.runner.default_tracker`) with each person rule: :data:`PERSON_LIFECYCLE`,
:data:`DETECTED_PERSON_LIFECYCLE` and a grid (birth confidence 0.4–0.55 × 2–4 hits). A ghost is a reported person track that
matches no truth person (one-to-one, Hungarian on planar distance within the evaluation's 5 m gate,
:func:`patriot.evaluation.matching.match_frame`). Writes JSON atomically to ``--out``.

    PYTHONPATH=src .venv/bin/python benchmarks/people_ghosts.py --threads 1 --data DIR [DIR ...]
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
from patriot.pipelines.runner import default_tracker, load_images
from patriot.records import DeckPose
from patriot.tracking.lifecycle import DETECTED_PERSON_LIFECYCLE, PERSON_LIFECYCLE, Lifecycle

GATE_M = 5.0  # the evaluation's matching gate
RULES: tuple[Lifecycle, ...] = (
    PERSON_LIFECYCLE,
    DETECTED_PERSON_LIFECYCLE,
    *(
        replace(PERSON_LIFECYCLE, birth_confidence=c, confirm_hits=n)
        for c in (0.4, 0.45, 0.5, 0.55)
        for n in (2, 3, 4)
    ),
)


def height_gate_config(choice: str) -> GroundConfig:
    """The ground stage's settings with the person height check ``choice``: ``default`` (as the
    stage ships), ``on`` (:class:`PersonHeightGate` at its defaults) or ``off``."""
    if choice == "default":
        return GroundConfig()
    return replace(GroundConfig(), person_height=PersonHeightGate() if choice == "on" else None)


def placed_people(
    dataset: RenderedDataset, stage, placer: GroundAssetPlacer
) -> list[tuple[float, list[DeckPose]]]:
    """Per time step: (t [s], the fused person poses placed from the people detector's boxes)."""
    steps = []
    for frame_set in dataset.frames():
        found = stage(load_images(frame_set.image_paths))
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
    placer = GroundAssetPlacer(height_gate_config(args.height_gate))
    rows = []
    if args.append and args.out.is_file():
        names = {path.name for path in args.data}
        rows = [row for row in json.loads(args.out.read_text())["datasets"] if row["dataset"] not in names]
    start = time.perf_counter()
    for dataset in datasets:
        steps = placed_people(dataset, stage, placer)
        first = dataset.frames()[0]
        row = {
            "dataset": dataset.root.name,
            "time_steps": len(dataset),
            "cameras": len(dataset.camera_by_name),
            "image_size": list(load_images({"c": next(iter(first.image_paths.values()))})["c"].shape[1::-1]),
            "crew": len([a for a in first.truth.assets if a.class_name == PERSON_CLASS]),
            "fused_people_per_step": round(sum(len(p) for _, p in steps) / max(len(steps), 1), 2),
            "rules": [],
        }
        for rule in RULES:
            scored = ghosts(dataset, steps, rule)
            row["rules"].append(
                {"birth_confidence": rule.birth_confidence, "confirm_hits": rule.confirm_hits, **scored}
            )
        rows.append(row)
        print(json.dumps(row), flush=True)
    result = {
        "machine": {"cpus": os.cpu_count(), "threads": args.threads, "device": args.device},
        "people_score_threshold": stage.score_threshold,
        "person_height_gate": None
        if placer.config.person_height is None
        else asdict(placer.config.person_height),
        "seconds_last_run": round(time.perf_counter() - start, 1),
        "datasets": rows,
        "overall": [
            {
                "birth_confidence": rule.birth_confidence,
                "confirm_hits": rule.confirm_hits,
                "confirm_window": rule.confirm_window,
                "ghosts_per_step": round(
                    sum(r["rules"][i]["ghosts"] for r in rows) / max(sum(r["time_steps"] for r in rows), 1), 4
                ),
                "time_steps": sum(r["time_steps"] for r in rows),
            }
            for i, rule in enumerate(RULES)
        ],
    }
    print(json.dumps(result["overall"]), flush=True)
    write_json(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
