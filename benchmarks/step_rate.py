"""Benchmark of the tracked aircraft at slow step rates: a pipeline on every ``k``-th time step of a
rendered clip (``--strides``), as a live loop that falls behind processes it (``patriot live``
takes the newest frames and drops the rest), once with the default tracker and once per
``--set NAME=VALUE`` variant of its :class:`patriot.tracking.TrackerConfig`.

Per stride and tracker: the seconds between steps, the tracked aircraft steps in spec (SPEC 5:
1 m, 0.5°), the truth aircraft steps with no track within 5 m (``missed``), false aircraft a step
and identity switches and IDF1 (py-motmetrics, :func:`patriot.tracking.metrics.tracking_metrics`, 1 m),
against the clip's truth at the steps processed. Deterministic (no clocks). The slow-step rules'
speed (``tentative_speed_mps``) is a bound, the fastest taxi of the shipped scenarios with a margin,
not a swept setting; the validation clip ``benchmarks/scenarios/live_validation.json`` checks that the
rules cost nothing. Prints JSON and writes it atomically to ``--out``. Not run in CI (minutes).

    patriot render benchmarks/scenarios/live_validation.json --out /tmp/live-val --scale 0.5
    PYTHONPATH=src .venv/bin/python benchmarks/step_rate.py --data /tmp/live-val --pipeline oracle \\
        --strides 1 3 6 10 --set continue_lost=false,tentative_speed_mps=5 \\
        --out benchmarks/results/step_rate_validation_oracle.json

and the same on the built-in clip (960×540, the live benchmark's) into
``step_rate_builtin_oracle.json`` and, with ``--pipeline hrnet --strides 6``,
``step_rate_builtin_hrnet.json``. On the validation clip every stride is 100 % in spec with or
without the rules; the built-in clip has the faster taxi (8.5 m/s).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import torch

from patriot.assets import aircraft_classes
from patriot.data.rendered import FrameSet, RenderedDataset
from patriot.errors import PatriotError
from patriot.evaluation.experiment import aircraft_truth
from patriot.evaluation.ground_metrics import records_of_classes
from patriot.evaluation.pose_metrics import evaluate_poses
from patriot.io import write_json
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import default_tracker, run_pipeline
from patriot.tracking.metrics import tracking_metrics
from patriot.tracking.roles import CrewTracker
from patriot.tracking.tracker_config import TrackerConfig


class EveryKth:
    """The time steps ``0, k, 2k, …`` of a rendered dataset, read as :func:`run_pipeline` reads a
    dataset (``frames()``, ``camera_by_name``, ``len``)."""

    def __init__(self, dataset: RenderedDataset, stride: int):
        self.camera_by_name = dataset.camera_by_name
        self._frames = dataset.frames()[::stride]

    def frames(self) -> list[FrameSet]:
        return self._frames

    def __len__(self) -> int:
        return len(self._frames)


def parse_settings(text: str) -> dict[str, Any]:
    """``NAME=VALUE,NAME=VALUE`` of :class:`TrackerConfig` number or flag fields; a one-line error
    for an unknown name or a bad value."""
    known = {f.name: f for f in fields(TrackerConfig)}
    settings: dict[str, Any] = {}
    for item in text.split(","):
        name, _, value = item.partition("=")
        name = name.strip()
        if name not in known or not value:
            raise PatriotError(f"--set: {item!r} is not NAME=VALUE of a tracker setting")
        default = getattr(TrackerConfig(), name)
        if isinstance(default, bool):
            if value.lower() not in ("true", "false"):
                raise PatriotError(f"--set: {name} takes true or false, got {value!r}")
            settings[name] = value.lower() == "true"
        elif isinstance(default, int | float):
            try:
                settings[name] = type(default)(value)
            except ValueError:
                raise PatriotError(f"--set: {name} takes a number, got {value!r}") from None
        else:
            raise PatriotError(f"--set: {name} is not a number or a flag")
    return settings


def tracker_with(settings: dict[str, Any]):
    """The run's default tracker with ``settings`` changed."""

    def make(pipeline) -> CrewTracker:
        base = default_tracker(pipeline)
        return CrewTracker(replace(base.config, **settings))

    return make


def score(dataset: RenderedDataset, stride: int, pipeline_name: str, settings: dict[str, Any]) -> dict:
    """One run of ``pipeline_name`` on every ``stride``-th step with the tracker's ``settings``."""
    steps = EveryKth(dataset, stride)
    pipeline = build_pipeline(pipeline_name)
    result = run_pipeline(steps, pipeline, tracker=tracker_with(settings)(pipeline), progress=False)
    processed = {f.frame for f in steps.frames()}
    truth = [r for r in aircraft_truth(dataset) if r.frame in processed]
    tracked = records_of_classes(result.tracked, frozenset(aircraft_classes()))
    scored = evaluate_poses(truth, tracked)
    identity = tracking_metrics(truth, tracked)
    overall = scored.overall
    frames = steps.frames()
    return {
        "steps": len(frames),
        "step_s": round(frames[1].t - frames[0].t, 3) if len(frames) > 1 else None,
        "in_spec_pct": round(overall.in_spec_pct, 2),
        "missed": overall.frames - overall.matched_frames,
        "aircraft_steps": overall.frames,
        "false_aircraft_per_step": round(float(scored.false_positives.mean()), 3),
        "id_switches": identity["id_switches"],
        "idf1": identity["idf1"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="a rendered clip")
    parser.add_argument("--pipeline", default="oracle")
    parser.add_argument("--strides", type=int, nargs="+", default=[1, 3, 6, 10])
    parser.add_argument(
        "--set", action="append", default=[], help="a tracker variant: NAME=VALUE[,NAME=VALUE]"
    )
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    try:
        if not (args.data / "cameras.json").is_file():
            raise PatriotError(f"--data {args.data}: not a rendered dataset (no cameras.json)")
        if any(k < 1 for k in args.strides):
            raise PatriotError("--strides: each stride must be >= 1")
        variants = {"default": {}, **{text: parse_settings(text) for text in args.set}}
        if args.out.is_dir():
            raise PatriotError(f"--out {args.out}: is a directory")
    except PatriotError as error:
        print(f"step_rate: {error}", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    dataset = RenderedDataset(args.data)
    rows: dict[str, dict[str, Any]] = {}
    for stride in args.strides:
        rows[str(stride)] = {}
        for label, settings in variants.items():
            rows[str(stride)][label] = score(dataset, stride, args.pipeline, settings)
            print(f"stride {stride} {label}: {rows[str(stride)][label]}", file=sys.stderr, flush=True)
    record = {
        "data": str(args.data),
        "pipeline": args.pipeline,
        "command": "benchmarks/step_rate.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "machine_load_1min": round(os.getloadavg()[0], 2),
        "strides": rows,
    }
    write_json(args.out, record)
    print(json.dumps(record, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
