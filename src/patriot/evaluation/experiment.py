"""The evaluation experiment (SPEC 5): run pipelines on a dataset and score them against the truth."""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from patriot.assets import aircraft_classes, load_aircraft
from patriot.choices import DEFAULT_GROUPING, Grouping, Solver
from patriot.data.rendered import RenderedDataset
from patriot.evaluation.coco_truth import observable_from_coco, truth_keypoints_from_coco
from patriot.evaluation.ground_metrics import (
    GroundClassMetrics,
    evaluate_ground,
    records_of_classes,
    seen_in_boxes,
)
from patriot.evaluation.keypoint_metrics import keypoint_pixel_errors
from patriot.evaluation.pose_metrics import FrameTiming, PipelineResult, evaluate_poses
from patriot.evaluation.report import write_report
from patriot.evaluation.true_meshes import FrameFollowingPipeline, TrueMeshes
from patriot.evaluation.type_confusion import TypeConfusion, type_confusion
from patriot.outputs import OutputDir, output_directory, prepare_output_dir
from patriot.pipelines.outline_config import OutlineConfig
from patriot.pipelines.registry import BOTTOM_UP_PIPELINES, build_pipeline
from patriot.pipelines.runner import RunResult, run_pipeline
from patriot.records import PosesRecord
from patriot.runtime import Runtime
from patriot.tracking.metrics import tracking_metrics


@dataclass(frozen=True)
class Variant:
    """One row group of the report: a pipeline with its solver (and the oracle's noise), and for
    an image pipeline whether its poses are refined on the outline (:mod:`patriot.pipelines.outline`;
    an :class:`OutlineConfig`: refined with those settings; None for the oracle, which reads
    labels); for a bottom-up pipeline, who groups its keypoints
    into aircraft (:data:`patriot.choices.GROUPINGS`; the default, "deck", is not
    named in the label; None: the pipeline's default); ``checkpoint``: the network's weights
    instead of its shipped file (named in the label by the file's stem); ``detector_checkpoint``: a
    top-down pipeline's detector weights instead of the shipped ``detector.pt`` (named in the label
    as ``detector STEM``); ``people_checkpoint``: their people detector's weights instead of the
    shipped ``people.pt`` (named as ``people STEM``); ``outline_mesh``: the outline fitted with each type's ``"nominal"``
    mesh, or with each aircraft's ``"true"`` one from the dataset's truth
    (:mod:`patriot.evaluation.true_meshes`)."""

    pipeline: str
    solver: Solver
    noise_px: float | None = None
    outline: bool | OutlineConfig | None = None
    grouping: Grouping | None = None
    checkpoint: Path | None = None
    detector_checkpoint: Path | None = None
    people_checkpoint: Path | None = None
    outline_mesh: str = "nominal"

    @property
    def label(self) -> str:
        noise = f" σ={self.noise_px:g}px" if self.noise_px is not None else ""
        named = [self.checkpoint.stem] if self.checkpoint is not None else []
        if self.detector_checkpoint is not None:
            named.append(f"detector {self.detector_checkpoint.stem}")
        if self.people_checkpoint is not None:
            named.append(f"people {self.people_checkpoint.stem}")
        weights = f" ({', '.join(named)})" if named else ""
        outline = "+outline" if self.outline else ""
        if self.outline and self.outline_mesh != "nominal":
            outline += f"({self.outline_mesh} mesh)"
        grouping = (
            f", {self.grouping} grouping" if self.grouping and self.grouping != DEFAULT_GROUPING else ""
        )
        return f"{self.pipeline}{weights}{noise} [{self.solver}{outline}{grouping}]"


def variants(
    pipelines: list[str],
    solvers: list[Solver],
    oracle_noise: list[float],
    outline: tuple[bool, ...] = (True,),
    grouping: Grouping = DEFAULT_GROUPING,
    checkpoint: Path | None = None,
    detector_checkpoint: Path | None = None,
    people_checkpoint: Path | None = None,
) -> list[Variant]:
    """Every pipeline × solver, the oracle × ``oracle_noise``, the others × ``outline`` settings;
    the bottom-up pipelines with ``grouping``; the network pipelines from ``checkpoint`` when given
    (None: their shipped weights), the top-down ones' detector from ``detector_checkpoint`` and
    their people detector from ``people_checkpoint``."""
    out = []
    for name in pipelines:
        grouped = grouping if name in BOTTOM_UP_PIPELINES else None
        for solver in solvers:
            if name == "oracle":
                out.extend(Variant(name, solver, noise) for noise in oracle_noise)
            else:
                detector = detector_checkpoint if name not in BOTTOM_UP_PIPELINES else None
                people = people_checkpoint if name not in BOTTOM_UP_PIPELINES else None
                out.extend(
                    Variant(
                        name,
                        solver,
                        outline=refine,
                        grouping=grouped,
                        checkpoint=checkpoint,
                        detector_checkpoint=detector,
                        people_checkpoint=people,
                    )
                    for refine in outline
                )
    return out


def aircraft_truth(dataset: RenderedDataset) -> list[PosesRecord]:
    """Truth records restricted to aircraft: the classes of the pose table (people and vehicles
    have a table of their own, :mod:`patriot.evaluation.ground_metrics`)."""
    return records_of_classes(list(dataset.truth.values()), frozenset(aircraft_classes()))


def run_variant(
    dataset: RenderedDataset,
    variant: Variant,
    seed: int = 0,
    progress: bool = True,
    runtime: Runtime | None = None,
    on_record: Callable[[PosesRecord], None] | None = None,
) -> RunResult:
    """Run one variant's pipeline over the dataset; ``runtime``: where its networks run (None:
    :data:`patriot.runtime.DEFAULT_RUNTIME`); ``on_record`` gets each tracked record as it is made."""
    options: dict[str, object] = {"seed": seed, "runtime": runtime}
    if variant.noise_px is not None:
        options["noise_px"] = variant.noise_px
    if variant.outline is not None:
        options["outline"] = variant.outline
    if variant.grouping is not None:
        options["grouping"] = variant.grouping
    if variant.checkpoint is not None:
        options["checkpoint"] = variant.checkpoint
    if variant.detector_checkpoint is not None:
        options["detector_checkpoint"] = variant.detector_checkpoint
    if variant.people_checkpoint is not None:
        options["people_checkpoint"] = variant.people_checkpoint
    pipeline = build_pipeline(variant.pipeline, solver=variant.solver, **options)
    if variant.outline_mesh == "true" and getattr(pipeline, "outline", None) is not None:
        meshes = TrueMeshes(dataset)
        pipeline.outline.models = meshes
        pipeline = FrameFollowingPipeline(pipeline, meshes)
    return run_pipeline(dataset, pipeline, progress=progress, on_record=on_record)


def frame_timings(run: RunResult) -> list[FrameTiming]:
    return [
        FrameTiming(
            frame=record.frame,
            seconds=timing["total"],
            stages={k: v for k, v in timing.items() if k != "total"},
        )
        for record, timing in zip(run.tracked, run.timings, strict=True)
    ]


@dataclass
class DatasetScores:
    """Every variant's scores on one dataset, keyed by the variant's label: the pose ``results``,
    the ``tracking`` metrics (py-motmetrics, 1 m gate), the ``keypoint_errors``, the
    ``type_confusion``, the people and vehicles' ``ground`` rows and the ``runs`` behind them;
    ``time_steps`` and ``cameras`` describe the dataset."""

    dataset_dir: Path
    time_steps: int
    cameras: int
    results: dict[str, PipelineResult] = field(default_factory=dict)
    tracking: dict[str, dict] = field(default_factory=dict)
    keypoint_errors: dict[str, dict] = field(default_factory=dict)
    type_confusion: dict[str, TypeConfusion] = field(default_factory=dict)
    ground: dict[str, dict[str, GroundClassMetrics]] = field(default_factory=dict)
    runs: dict[str, RunResult] = field(default_factory=dict)


def score_dataset(
    dataset_dir: Path,
    variants_to_run: list[Variant],
    *,
    seed: int = 0,
    progress: bool = True,
    runtime: Runtime | None = None,
    on_record: Callable[[Variant, PosesRecord], None] | None = None,
) -> DatasetScores:
    """Run each variant (its networks on ``runtime``) over the dataset and score its tracked poses
    against the aircraft truth; nothing is written. ``on_record`` gets each variant's tracked
    records as they are made (a board following the run)."""
    dataset = RenderedDataset(dataset_dir)
    truth = aircraft_truth(dataset)
    where = str(dataset.root / "annotations.json")
    observable = observable_from_coco(dataset.coco, min_visible=6, where=where)
    aircraft = set(aircraft_classes())
    true_keypoints = [
        (frame, kp)
        for frame, kp in truth_keypoints_from_coco(dataset.coco, where=where)
        if kp.class_name in aircraft
    ]
    keypoint_names = load_aircraft("fa18").keypoint_names
    scores = DatasetScores(Path(dataset_dir), len(dataset), len(dataset.cameras))
    all_truth = sorted(dataset.truth.values(), key=lambda r: r.frame)
    seen = seen_in_boxes(dataset.frames())
    for variant in variants_to_run:
        feed = None if on_record is None else functools.partial(on_record, variant)
        run = run_variant(dataset, variant, seed=seed, progress=progress, runtime=runtime, on_record=feed)
        label = variant.label
        scores.runs[label] = run
        tracked_aircraft = records_of_classes(run.tracked, aircraft)
        scores.results[label] = evaluate_poses(
            truth, tracked_aircraft, timings=frame_timings(run), observable=observable
        )
        scores.tracking[label] = tracking_metrics(truth, tracked_aircraft, gate_m=1.0)
        estimated = [(frame, kp) for frame, sets in run.keypoints.items() for kp in sets]
        scores.keypoint_errors[label] = keypoint_pixel_errors(true_keypoints, estimated, keypoint_names)
        scores.type_confusion[label] = type_confusion(truth, tracked_aircraft)
        scores.ground[label] = evaluate_ground(all_truth, run.tracked, seen=seen)
    return scores


def evaluate_dataset(
    dataset_dir: Path,
    out_dir: Path | OutputDir,
    variants_to_run: list[Variant],
    *,
    seed: int = 0,
    progress: bool = True,
    force: bool = False,
    runtime: Runtime | None = None,
    on_record: Callable[[Variant, PosesRecord], None] | None = None,
) -> tuple[dict[str, PipelineResult], dict[str, RunResult], dict[str, dict[str, GroundClassMetrics]]]:
    """Run each variant (its networks on ``runtime``), score it, write REPORT_DIR (report.md,
    metrics.json, plots/); ``on_record`` as in :func:`score_dataset`. Returns the aircraft's
    scores, the runs and the people and vehicles' rows (variant → class → row), each by variant.

    ``out_dir`` is checked before any run (:func:`patriot.outputs.prepare_output_dir`: an existing
    directory is replaced only when empty, a PATRIOT output, or with ``force``) and the report is
    built in a temporary sibling, moved into place when complete.
    """
    target = (
        out_dir
        if isinstance(out_dir, OutputDir)
        else prepare_output_dir(out_dir, "eval", force=force, inputs=[dataset_dir])
    )
    scores = score_dataset(
        dataset_dir, variants_to_run, seed=seed, progress=progress, runtime=runtime, on_record=on_record
    )
    notes = [
        f"Dataset: {dataset_dir} ({scores.time_steps} time steps × {scores.cameras} cameras).",
        "The pose table scores the aircraft; an asset counts as observable in a frame when some camera "
        "sees ≥ 6 of its keypoints. People and vehicles are scored in a table of their own.",
        "Times are per time step (all cameras) on this machine, from reading the frames to the tracker's output.",
    ]
    with output_directory(target) as tmp:
        write_report(
            tmp,
            scores.results,
            scenario_name=Path(dataset_dir).name,
            tracking=scores.tracking,
            keypoint_errors=scores.keypoint_errors,
            type_confusion={label: c.to_json() for label, c in scores.type_confusion.items()},
            notes=notes,
            ground=scores.ground,
        )
    return scores.results, scores.runs, scores.ground
