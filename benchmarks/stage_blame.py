"""Which stage of the ``hrnet`` pipeline loses each aircraft time step that ends out of spec.

    PYTHONPATH=src .venv/bin/python benchmarks/stage_blame.py --suite validation \\
        --cache /tmp/kp/cache --threads 1 --out benchmarks/results/stage_blame_validation.json

The pipeline (deck solver, outline on, the shipped weights or ``$PATRIOT_WEIGHTS``'s, as the notes
of the output say: the suite's ``hrnet [deck+outline]`` row) runs over each scenario's cached render (:func:`patriot.synth.render_cache.plan_cache`; a
scenario not in the cache is refused, nothing is rendered) with the runner's own step
(:func:`patriot.pipelines.runner.process_step`) and tracker. Two recorders sit in the pipeline
without changing it: one around its detector stage (the aircraft boxes of each camera) and one
around its outline refiner (the fused poses it is handed, i.e. the solver's). The keypoint sets
are the step's own (``FrameEstimate.keypoints``, and the sets with too few keypoints to solve).

Each truth aircraft time step is scored three times with :func:`patriot.evaluation.pose_metrics.
evaluate_poses` (the report's matching and spec: 1 m, 0.5°): the solved poses (before the outline),
the refined poses (after it) and the tracked ones (the report's). A step out of spec on the
tracked poses is put on the FIRST stage that failed, in pipeline order:

- ``unseen``: no camera has a truth box of the aircraft (nothing could have found it);
- ``detector``: in no camera that has a truth box is there a detector box of it. Per camera the
  truth aircraft boxes (the visible mesh's) and the detector's aircraft boxes are matched one to
  one by SciPy's Hungarian method on IoU (torchvision ``ops.box_iou``) with IoU ≥ ``MATCH_IOU``
  (0.5, the COCO/PASCAL match of a detection to its object); or every match has the wrong class.
  The crops the pipeline adds at a track's prediction are not the detector's boxes: an aircraft
  found only through them is still the detector's loss;
- ``keypoints``: in every camera where a detector box of the right class matched, the median
  pixel error of the truth's visible keypoints (COCO v = 2) exceeds ``KEYPOINT_PX`` (3 px at the
  render's scale); a visible keypoint the network did not report counts as infinitely off, and a
  matched box whose keypoint set was not kept as infinitely off too;
- ``solver``: the keypoints were good in some camera but the solved (fused, pre-outline) pose is
  out of spec;
- ``outline``: the solved pose was in spec and the refined one is not;
- ``tracker``: the refined pose was in spec and the track's is not (or there is no track).

Why these thresholds suffice to name a stage. IoU 0.5 is the detection benchmarks' own test of
"this box is that object"; a box that does not reach it yields a crop the keypoint network was
not trained on (training crops are the truth box grown by the same padding). 3 px is what the
solver is known to cope with: the oracle pipeline, fed the truth keypoints with 1 px of Gaussian
noise per axis (a median error of σ·√(2 ln 2) = 1.18 px), is in spec on about 97 % of the
validation suite's aircraft steps (``docs/results/rigs/report.md``), so keypoints within about
three times that median leave the pose to the solver, and keypoints beyond it in every camera
that boxed the aircraft are poorer than that measurement covers. At 960×540 an
aircraft is 100–300 px long, so 3 px is 1–3 % of it. The fusion of several cameras and the
outline can still bring such a step into spec; the output gives, for the steps in spec, the best
camera's median error (its distribution and how many exceed the threshold), so the margin can be
read off the run itself. The stage named is the first that failed; a later stage may have failed
too (the steps the outline brought back in spec after a solver failure are counted apart).

Output (``--out``, written atomically): per scenario and overall, the aircraft steps, those in
spec, the count per stage, a detail of the detector's (no box, or boxes of another type only) and
the solver's failures (no solved pose of the type within 5 m), the counts again at other keypoint
thresholds (:data:`SENSITIVITY_PX`), the same per aircraft type and wing state, and the
out-of-spec steps one by one (the stage and each seeing camera's match and keypoint error).
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import sys
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torchvision

from patriot.assets import aircraft_classes
from patriot.commands.threads import apply_threads, positive_int
from patriot.data.rendered import FrameSet, RenderedDataset
from patriot.errors import PatriotError
from patriot.evaluation.experiment import aircraft_truth
from patriot.evaluation.matching import gated_assignment
from patriot.evaluation.pose_metrics import evaluate_poses
from patriot.io import write_json
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import default_tracker, process_step
from patriot.pipelines.weights import ENVIRONMENT as WEIGHTS_ENVIRONMENT
from patriot.records import DeckPose, Detections, Keypoints, PosesRecord
from patriot.synth.render_cache import plan_cache
from patriot.synth.suites import load_suite

MATCH_IOU = 0.5  # a detector box is the aircraft's when IoU ≥ this (COCO/PASCAL's match)
KEYPOINT_PX = 3.0  # median visible-keypoint error, render pixels, above which a camera's keypoints are bad
VISIBLE = 2  # COCO keypoint visibility: labelled and visible

SENSITIVITY_PX = (1.5, 2.0, 3.0, 4.5, 6.0)  # other keypoint thresholds the counts are also given at
STAGES = ("unseen", "detector", "keypoints", "solver", "outline", "tracker")


class RecordingDetector:
    """The pipeline's detector stage, unchanged, keeping its last output: camera → aircraft
    :class:`Detections`. ``alter`` (tests) may rewrite that output before the pipeline sees it."""

    def __init__(
        self, stage: Any, alter: Callable[[dict[str, Detections]], dict[str, Detections]] | None = None
    ):
        self._stage, self._alter = stage, alter
        self.last: dict[str, Detections] = {}

    def __call__(self, images: dict[str, np.ndarray]) -> dict[str, Detections]:
        found = self._stage(images)
        if self._alter is not None:
            found = self._alter(found)
        self.last = dict(found)
        return found

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stage, name)


class RecordingRefiner:
    """The pipeline's outline refiner, unchanged, keeping a copy of the first poses it is handed
    in a time step (the solver's fused poses); ``first_input`` is None until it is called."""

    def __init__(self, refiner: Any):
        self._refiner = refiner
        self.first_input: list[DeckPose] | None = None

    def refine(self, poses, images, cameras, priors=None):
        if self.first_input is None:
            self.first_input = copy.deepcopy(list(poses))
        return self._refiner.refine(poses, images, cameras, priors)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._refiner, name)


@dataclass
class CameraView:
    """One truth aircraft in one camera that has its truth box: ``detected_class`` is the matched
    detector box's class (None: no box matched), ``iou`` its IoU, ``keypoint_median_px`` the
    median error of the visible keypoints (render pixels; inf: a visible keypoint missing from
    the set or no set kept; None: no box matched)."""

    camera: str
    detected_class: str | None
    iou: float | None
    keypoint_median_px: float | None


@dataclass
class AircraftStep:
    """One truth aircraft at one time step, with what each stage made of it."""

    scenario: str
    frame: int
    asset_id: str
    class_name: str
    wings: str | None
    views: list[CameraView] = field(default_factory=list)
    solved_in_spec: bool = False
    refined_in_spec: bool = False
    tracked_in_spec: bool = False
    solved_matched: bool = False  # a solved pose of its type within the report's 5 m gate

    @property
    def group(self) -> str:
        return f"{self.class_name}-{self.wings or 'unknown'}"

    def good_keypoint_views(self, keypoint_px: float = KEYPOINT_PX) -> list[CameraView]:
        return [v for v in self.right_class_views() if (v.keypoint_median_px or math.inf) <= keypoint_px]

    def right_class_views(self) -> list[CameraView]:
        return [v for v in self.views if v.detected_class == self.class_name]


def _boxed(step: AircraftStep) -> bool:
    """Whether some seeing camera has a detector box matched to the aircraft (of any type)."""
    return any(v.detected_class is not None for v in step.views)


def first_failed_stage(step: AircraftStep, keypoint_px: float = KEYPOINT_PX) -> str | None:
    """The first stage (:data:`STAGES`) that lost ``step``; None when the tracked pose is in spec.
    ``keypoint_px``: the keypoint stage's threshold (render pixels)."""
    if step.tracked_in_spec:
        return None
    if not step.views:
        return "unseen"
    if not step.right_class_views():
        return "detector"  # no box matched in any seeing camera, or only boxes of another type
    if not step.good_keypoint_views(keypoint_px):
        return "keypoints"
    if not step.solved_in_spec:
        return "solver"
    if not step.refined_in_spec:
        return "outline"
    return "tracker"


def box_matches(truth_boxes: np.ndarray, detected_boxes: np.ndarray) -> list[tuple[int, int, float]]:
    """(truth index, detection index, IoU) one-to-one pairs with IoU ≥ :data:`MATCH_IOU`, the most
    pairs and then the most total IoU; boxes (n, 4) and (m, 4) [x0, y0, x1, y1] pixels. IoU by
    torchvision's ``ops.box_iou``, the assignment by the evaluation's Hungarian
    (:func:`patriot.evaluation.matching.gated_assignment`)."""
    if len(truth_boxes) == 0 or len(detected_boxes) == 0:
        return []
    iou = torchvision.ops.box_iou(
        torch.as_tensor(truth_boxes, dtype=torch.float64),
        torch.as_tensor(detected_boxes, dtype=torch.float64),
    ).numpy()
    return [(i, j, float(iou[i, j])) for i, j in gated_assignment(-iou, iou >= MATCH_IOU)]


def keypoint_median_px(truth_xy: np.ndarray, visible: np.ndarray, found: Keypoints | None) -> float:
    """Median pixel error over the visible truth keypoints (k, 2); a keypoint ``found`` lacks
    (confidence 0), or no set at all, is infinitely off; inf when none is visible."""
    if found is None or not visible.any():
        return math.inf
    error = np.linalg.norm(found.xy - truth_xy, axis=1)
    error = np.where(found.confidence > 0, error, math.inf)
    return float(np.median(error[visible]))


def _sets_by_source(sets: Sequence[Keypoints]) -> dict[tuple[str, int], Keypoints]:
    """Keypoint sets of detector boxes by (camera, detection index) from their ``cam#index`` source
    (the crops at a track's prediction, ``cam#index@track``, are not the detector's)."""
    out = {}
    for found in sets:
        source = found.asset_id or ""
        if "#" not in source or "@" in source:
            continue
        camera, index = source.rsplit("#", 1)
        out[(camera, int(index))] = found
    return out


def camera_views(
    frame_set: FrameSet, detections: dict[str, Detections], sets: Sequence[Keypoints]
) -> dict[str, list[CameraView]]:
    """Truth aircraft id → its views in the cameras that have its truth box."""
    aircraft = set(aircraft_classes())
    by_source = _sets_by_source(sets)
    true_keypoints = {(k.asset_id, k.camera): k for k in frame_set.keypoints}
    views: dict[str, list[CameraView]] = {}
    for camera in sorted({b.camera for b in frame_set.boxes}):
        truth = [b for b in frame_set.boxes if b.camera == camera and b.class_name in aircraft]
        if not truth:
            continue
        found = detections.get(camera)
        boxes = found.boxes if found is not None else np.zeros((0, 4))
        pairs = {i: (j, iou) for i, j, iou in box_matches(np.array([b.bbox for b in truth]), boxes)}
        for i, box in enumerate(truth):
            view = CameraView(camera, None, None, None)
            if i in pairs:
                j, iou = pairs[i]
                labelled = true_keypoints.get((box.asset_id, camera))
                median = math.inf
                if labelled is not None:
                    median = keypoint_median_px(
                        labelled.xy, labelled.visibility == VISIBLE, by_source.get((camera, j))
                    )
                view = CameraView(camera, found.class_names[j], round(iou, 4), median)
            views.setdefault(box.asset_id, []).append(view)
    return views


def _scored(
    truth: list[PosesRecord], estimates: list[PosesRecord]
) -> dict[tuple[int, str], tuple[bool, bool]]:
    """(frame, truth id) → (in spec, matched) by the report's scoring."""
    result = evaluate_poses(truth, estimates)
    return {
        (int(frame), asset_id): (bool(ok), bool(matched))
        for asset_id, series in result.series.items()
        for frame, ok, matched in zip(series.frames, series.in_spec, series.matched, strict=True)
    }


def blame_dataset(
    dataset: RenderedDataset,
    scenario: str,
    *,
    max_steps: int | None = None,
    alter_detections: Callable[[dict[str, Detections]], dict[str, Detections]] | None = None,
    pipeline: Any = None,
) -> list[AircraftStep]:
    """Run ``hrnet`` (deck solver, outline on; or ``pipeline``, an hrnet-like pipeline with
    ``detector`` and ``outline``) over the first ``max_steps`` time steps (None: all) and return
    every truth aircraft step with its views and its in-spec flags at the three stages."""
    pipeline = pipeline if pipeline is not None else build_pipeline("hrnet", solver="deck", seed=0)
    detector = RecordingDetector(pipeline.detector, alter_detections)
    pipeline.detector = detector
    refiner = RecordingRefiner(pipeline.outline) if pipeline.outline is not None else None
    pipeline.outline = refiner
    tracker = default_tracker()
    aircraft = frozenset(aircraft_classes())
    frames = dataset.frames()[:max_steps] if max_steps is not None else dataset.frames()
    solved, refined, tracked = [], [], []
    views: dict[int, dict[str, list[CameraView]]] = {}
    for frame_set in frames:
        if refiner is not None:
            refiner.first_input = None
        step = process_step(frame_set, dataset.camera_by_name, pipeline, tracker)
        estimate = step.estimate
        before = (
            refiner.first_input if refiner is not None and refiner.first_input is not None else estimate.poses
        )
        for records, poses in ((solved, before), (refined, estimate.poses), (tracked, step.tracked.assets)):
            records.append(
                PosesRecord(estimate.frame, estimate.t, None, [p for p in poses if p.class_name in aircraft])
            )
        sets = [*estimate.keypoints, *getattr(pipeline, "few_keypoint_sets", [])]
        views[frame_set.frame] = camera_views(frame_set, detector.last, sets)
    kept = {f.frame for f in frames}
    truth = [r for r in aircraft_truth(dataset) if r.frame in kept]
    scored = [_scored(truth, records) for records in (solved, refined, tracked)]
    steps = []
    for record in truth:
        for pose in record.assets:
            key = (record.frame, pose.id)
            steps.append(
                AircraftStep(
                    scenario,
                    record.frame,
                    pose.id,
                    pose.class_name,
                    pose.wings,
                    views.get(record.frame, {}).get(pose.id, []),
                    *(flag.get(key, (False, False))[0] for flag in scored),
                    scored[0].get(key, (False, False))[1],
                )
            )
    return steps


def _json_float(value: float | None) -> float | str | None:
    if value is None or math.isfinite(value):
        return value
    return "inf"


def summarize(steps: Sequence[AircraftStep]) -> dict[str, Any]:
    """Counts: aircraft steps, in spec, per first failed stage, and the same per type/wing state."""

    def counts(group: Sequence[AircraftStep]) -> dict[str, Any]:
        stages = Counter(first_failed_stage(s) for s in group)
        return {
            "aircraft_steps": len(group),
            "in_spec": stages.pop(None, 0),
            "stages": {stage: stages.get(stage, 0) for stage in STAGES},
            "detail": {
                # the detector: no box in any seeing camera, or boxes of another type only
                "detector_no_box": sum(
                    1 for s in group if first_failed_stage(s) == "detector" and not _boxed(s)
                ),
                "detector_wrong_class": sum(
                    1 for s in group if first_failed_stage(s) == "detector" and _boxed(s)
                ),
                # the solver: no solved pose of the type within 5 m, or one out of spec
                "solver_no_pose": sum(
                    1 for s in group if first_failed_stage(s) == "solver" and not s.solved_matched
                ),
                # solver failures whose pose the outline brought back in spec (the tracker then lost it)
                "solver_failed_outline_recovered": sum(
                    1 for s in group if first_failed_stage(s) == "solver" and s.refined_in_spec
                ),
            },
            # the counts again with the keypoint stage's threshold at other values (render pixels)
            "by_keypoint_threshold_px": {
                f"{px:g}": dict(Counter(first_failed_stage(s, px) for s in group if not s.tracked_in_spec))
                for px in SENSITIVITY_PX
            },
        }

    groups = sorted({s.group for s in steps})
    best = [
        min(v.keypoint_median_px for v in s.right_class_views())
        for s in steps
        if s.tracked_in_spec and s.right_class_views()
    ]
    finite = np.array([b for b in best if math.isfinite(b)])
    return {
        **counts(steps),
        "by_type_and_wings": {g: counts([s for s in steps if s.group == g]) for g in groups},
        "in_spec_best_camera_keypoint_median_px": {
            "n": len(best),
            "median": round(float(np.median(finite)), 3) if finite.size else None,
            "p95": round(float(np.percentile(finite, 95)), 3) if finite.size else None,
            "over_threshold": int(sum(1 for b in best if b > KEYPOINT_PX)),
            "values": sorted(_json_float(round(b, 2)) for b in best if math.isfinite(b))
            + ["inf"] * sum(1 for b in best if not math.isfinite(b)),
        },
    }


def step_json(step: AircraftStep) -> dict[str, Any]:
    data = asdict(step)
    data["stage"] = first_failed_stage(step)
    for view in data["views"]:
        view["keypoint_median_px"] = _json_float(view["keypoint_median_px"])
    del data["scenario"]
    return data


def blame_report(
    by_scenario: dict[str, list[AircraftStep]], suite: str | None, notes: Sequence[str]
) -> dict[str, Any]:
    every = [s for steps in by_scenario.values() for s in steps]
    return {
        "suite": suite,
        "pipeline": "hrnet [deck+outline]",
        "thresholds": {
            "match_iou": MATCH_IOU,
            "keypoint_median_px": KEYPOINT_PX,
            "spec_m": 1.0,
            "spec_deg": 0.5,
        },
        "stages": list(STAGES),
        "overall": summarize(every),
        "scenarios": {
            name: {
                **summarize(steps),
                "out_of_spec": [step_json(s) for s in steps if not s.tracked_in_spec],
            }
            for name, steps in by_scenario.items()
        },
        "notes": list(notes),
    }


def weights_note() -> str:
    """Which weights the pipeline loaded: the shipped ones, or ``$PATRIOT_WEIGHTS``'s."""
    chosen = os.environ.get(WEIGHTS_ENVIRONMENT)
    return f"Weights: ${WEIGHTS_ENVIRONMENT}={chosen}." if chosen else "Weights: the shipped ones."


def _datasets(args: argparse.Namespace) -> tuple[str | None, list[tuple[str, Path]]]:
    """(suite name, [(scenario, render folder)]); every render checked before any run."""
    suite = load_suite(args.suite)
    entries = plan_cache(suite.scenarios, args.cache, suite.scale)
    chosen = [e for e in entries if not args.scenario or e.item.scenario.name in args.scenario]
    unknown = sorted(set(args.scenario or []) - {e.item.scenario.name for e in entries})
    if unknown:
        raise PatriotError(f"--scenario {unknown[0]}: not in the {suite.name} suite")
    missing = [e for e in chosen if not e.cached]
    if missing:
        raise PatriotError(
            f"{missing[0].path}: not rendered; run `patriot eval --suite {args.suite} --cache {args.cache}` first"
        )
    return suite.name, [(e.item.scenario.name, e.path) for e in chosen]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--suite", default="validation", help="suite name or folder (default: validation)")
    parser.add_argument("--scenario", action="append", help="only this scenario of the suite (repeatable)")
    parser.add_argument("--cache", type=Path, default=Path("/tmp/kp/cache"), help="render cache folder")
    parser.add_argument("--max-steps", type=positive_int, help="first N time steps of each scenario")
    parser.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument("--out", type=Path, help="JSON file to write (atomically)")
    args = parser.parse_args(argv)
    try:
        if args.out is not None and args.out.is_dir():
            raise PatriotError(f"--out {args.out}: a directory, not a file")
        if args.out is not None and not args.out.parent.is_dir():
            raise PatriotError(f"--out {args.out}: no folder {args.out.parent}")
        suite, datasets = _datasets(args)
        apply_threads(args.threads)
        by_scenario = {}
        for number, (name, path) in enumerate(datasets, start=1):
            print(f"[{number}/{len(datasets)}] {name}", file=sys.stderr, flush=True)
            by_scenario[name] = blame_dataset(RenderedDataset(path), name, max_steps=args.max_steps)
            counts = summarize(by_scenario[name])
            print(
                f"  in spec {counts['in_spec']}/{counts['aircraft_steps']}: {counts['stages']}",
                file=sys.stderr,
            )
    except PatriotError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    notes = [f"Renders: {args.cache}; torch threads {args.threads}.", weights_note()]
    if args.max_steps:
        notes.append(f"First {args.max_steps} time steps of each scenario.")
    report = blame_report(by_scenario, suite, notes)
    if args.out is not None:
        write_json(args.out, report)
    overall = report["overall"]
    print(
        f"in spec {overall['in_spec']}/{overall['aircraft_steps']}; first failed stage: {overall['stages']}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
