"""Benchmark of the outline refinement's work with each detector: the ``hrnet`` pipeline on a
rendered clip, tracked as ``patriot track`` runs it, over the first ``--frames`` time steps, once per
``--detector LABEL=CKPT``.

Per detector: the outline fits a time step (a fit: the search from one start pose) and per true
aircraft of the step, the aircraft poses the refinement passed over as serving no track
(``outline_unexplained``: keypoints no type explains, no track near,
:meth:`patriot.pipelines.outline.OutlineRefiner.answers_to_nothing`), the tracked aircraft whose
search was held to its narrow fits (``outline_held``:
:mod:`patriot.pipelines.outline_search_memory`), the milliseconds per camera
frame of each stage and in all (median over the steps after the first, a warm-up; the pipeline's
own stage clocks and the tracker's), and the tracked aircraft in spec (SPEC 5: 1 m, 0.5°), false
aircraft a step, against the clip's truth; ``outline_ms_per_step`` is the outline stage's median
milliseconds over a whole time step (all its cameras). With ``--poses DIR`` each detector's
tracked records go to ``DIR/LABEL.jsonl`` (SPEC poses lines), to compare two code versions' poses
step by step. With ``--without-search-memory`` each detector runs first with the outline's search
memory off (``search_hold_steps=0``, :mod:`patriot.pipelines.outline_search_memory`), labelled
``LABEL/no-search-memory``, so that the memory's fits and milliseconds compare within one run.
The fits do not depend on the machine; the times
depend on it and on its load, so compare detectors within one run (``machine`` records the load).
Prints JSON and writes it atomically to ``--out``. Not run in CI (minutes).

    .venv/bin/python benchmarks/outline_fits.py --data runs/demo/render --frames 20 --threads 1 \\
        --detector shipped=src/patriot/weights/detector.pt \\
        --detector sized=runs/weights_det2/detector-sized.pt --out benchmarks/results/outline_fits.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from tqdm import tqdm

from patriot.assets import aircraft_classes
from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from patriot.evaluation.experiment import aircraft_truth
from patriot.evaluation.ground_metrics import records_of_classes
from patriot.evaluation.pose_metrics import evaluate_poses
from patriot.io import write_json, write_jsonl
from patriot.pipelines.outline_config import OutlineConfig
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import default_tracker, process_step


@dataclass(frozen=True)
class DetectorRun:
    """One detector's run over the clip's first steps: ``fits_per_step`` (one per step), their
    mean, the mean per true aircraft, ``unexplained_per_step`` (poses passed over),
    ``held_per_step`` (searches held to their narrow fits), ``ms_per_camera_frame`` (median per
    stage and ``total``), ``outline_ms_per_step`` (median), ``in_spec_pct`` and ``false_aircraft_per_step`` of the tracked
    aircraft."""

    label: str
    checkpoint: str
    sha256: str
    detector_input: str
    fits_per_step: list[int]
    mean_fits_per_step: float
    mean_fits_per_true_aircraft: float
    unexplained_per_step: list[int]
    held_per_step: list[int]
    ms_per_camera_frame: dict[str, float]
    outline_ms_per_step: float
    in_spec_pct: float
    false_aircraft_per_step: float


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def run_detector(
    dataset: RenderedDataset,
    label: str,
    checkpoint: Path,
    frames: int,
    poses_dir: Path | None = None,
    outline: OutlineConfig | bool = True,
) -> DetectorRun:
    """The hrnet pipeline with ``checkpoint`` as its detector over ``dataset``'s first ``frames``
    steps, tracked by the tracker every run uses; its tracked records to ``poses_dir/LABEL.jsonl``
    where given. ``outline``: the refiner's settings (True: the defaults)."""
    pipeline = build_pipeline("hrnet", detector_checkpoint=checkpoint, outline=outline)
    tracker = default_tracker(pipeline)
    cameras = dataset.camera_by_name
    steps = dataset.frames()[:frames]
    fits, unexplained, held, tracked = [], [], [], []
    per_stage: dict[str, list[float]] = {}
    outline_ms: list[float] = []
    records = []
    true_aircraft = []
    truth = {record.frame: record for record in aircraft_truth(dataset)}
    for index, frame_set in enumerate(tqdm(steps, desc=label, unit="step")):
        step = process_step(frame_set, cameras, pipeline, tracker)
        counts = step.estimate.stage_counts
        fits.append(int(counts.get("outline_fits", 0)))
        unexplained.append(int(counts.get("outline_unexplained", 0)))
        held.append(int(counts.get("outline_held", 0)))
        tracked.append(step.tracked)
        records.append(step.tracked.to_json())
        true_aircraft.append(len(truth[frame_set.frame].assets) if frame_set.frame in truth else 0)
        if index == 0:
            continue  # warm-up: oneDNN primitive creation, ONNX sessions
        seen = len(frame_set.image_paths)
        outline_ms.append(1000.0 * step.timing.get("outline", 0.0))
        for stage, seconds in step.timing.items():
            if stage != "read_images":
                per_stage.setdefault(stage, []).append(1000.0 * seconds / seen)
    if poses_dir is not None:
        write_jsonl(poses_dir / f"{label.replace('/', '-')}.jsonl", records)
    tracked = records_of_classes(tracked, frozenset(aircraft_classes()))  # the pose table's classes
    scores = evaluate_poses([truth[r.frame] for r in tracked], tracked).overall
    detector = pipeline.detector.config  # type: ignore[attr-defined]
    return DetectorRun(
        label=label,
        checkpoint=str(checkpoint),
        sha256=sha256(checkpoint),
        detector_input=f"{detector.min_size}x{detector.max_size}",
        fits_per_step=fits,
        mean_fits_per_step=round(statistics.mean(fits), 2),
        mean_fits_per_true_aircraft=round(sum(fits) / max(sum(true_aircraft), 1), 2),
        unexplained_per_step=unexplained,
        held_per_step=held,
        ms_per_camera_frame={stage: round(statistics.median(v), 1) for stage, v in per_stage.items()},
        outline_ms_per_step=round(statistics.median(outline_ms), 1),
        in_spec_pct=round(scores.in_spec_pct, 2),
        false_aircraft_per_step=round(scores.false_positives_per_frame, 3),
    )


def parse_detector(text: str) -> tuple[str, Path]:
    label, sep, path = text.partition("=")
    if not sep or not label or not path:
        raise argparse.ArgumentTypeError(f"{text!r}: expected LABEL=CHECKPOINT")
    return label, Path(path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, default=Path("runs/demo/render"), help="a rendered clip")
    parser.add_argument("--frames", type=int, default=20, help="time steps run (default 20)")
    parser.add_argument(
        "--detector",
        type=parse_detector,
        action="append",
        required=True,
        help="LABEL=CHECKPOINT, once per detector",
    )
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/outline_fits.json"))
    parser.add_argument(
        "--without-search-memory",
        action="store_true",
        help="also run each detector with the outline's search memory off, first",
    )
    parser.add_argument(
        "--poses", type=Path, default=None, help="a directory for each detector's tracked records"
    )
    args = parser.parse_args(argv)
    if args.frames < 2:
        print(
            "benchmarks/outline_fits.py: --frames must be at least 2 (the first is a warm-up)",
            file=sys.stderr,
        )
        return 2
    missing = [str(path) for _, path in args.detector if not path.is_file()]
    if missing:
        print(f"benchmarks/outline_fits.py: {missing[0]}: no such checkpoint", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    try:
        dataset = RenderedDataset(args.data)
        variants: list[tuple[str, OutlineConfig | bool]] = [("", True)]
        if args.without_search_memory:
            variants.insert(0, ("/no-search-memory", OutlineConfig(search_hold_steps=0)))
        runs = [
            run_detector(dataset, label + suffix, path, args.frames, args.poses, outline)
            for label, path in args.detector
            for suffix, outline in variants
        ]
    except PatriotError as error:
        print(f"benchmarks/outline_fits.py: {error}", file=sys.stderr)
        return 2
    result = {
        "data": str(args.data),
        "time_steps": min(args.frames, len(dataset)),
        "cameras": len(dataset.cameras),
        "pipeline": "hrnet (deck solver, outline on, tracked)",
        "machine": {
            "cpus": os.cpu_count(),
            "threads": args.threads,
            "load_average_1min": round(os.getloadavg()[0], 2),
        },
        "runs": [asdict(run) for run in runs],
    }
    print(json.dumps(result, indent=2))
    write_json(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
