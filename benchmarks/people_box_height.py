"""The people detector's box-height error against the renderer's truth boxes, and how a person
box's height compares with a person's at the range its foot ray gives
(:mod:`patriot.geometry.person_height`), on rendered validation datasets.

For every camera frame of each ``--data`` dataset the people detector (at its own score threshold,
:mod:`patriot.pipelines.people_stage`) finds person boxes; they are matched one-to-one to the
labelled person boxes (IoU ≥ ``--iou``, ``people_tiles.match_boxes``). Only truth boxes whole in
the image (their top and bottom inside it, the visible box within 1.5 px of the whole mesh's box
on every edge: no occluder cut them) count. For each matched pair:

- ``detector``: the detected box's height − the truth box's height, px;
- ``model``: the truth box's height − the expected height of an upright body of
  :data:`~patriot.geometry.ground_point.PERSON_HEIGHT_M` facing the camera at the truth box's
  foot ray (:func:`~patriot.geometry.person_height.expected_person_height_px`), px;
- ``gate``: the detected box's height − the expected height at the detected box's foot ray, px:
  what :class:`~patriot.geometry.person_height.PersonHeightGate` sees of a true person.

Each is summarised per bin of the truth box's height (median and robust σ, 1.4826 × the median
absolute deviation), and the gate's σ model ``σ² = a² + c² h²`` (h the expected height) is fitted
to the ``gate`` bins' σ² by SciPy's non-negative least squares (``scipy.optimize.nnls``), weighted
by their counts: ``a`` is ``box_sigma_px``, and ``box_sigma_fraction`` = √(c² − (σ_H / H)²) (the
body-height term is the gate's own). Detected boxes that overlap no labelled person at IoU 0.1
are false boxes; for them and for the true ones, the share that the gate (at the fitted σ, and at
the shipped :class:`PersonHeightGate`) passes at each of ``TOLERANCES``: within that many σ of the
expected range (the body facing the camera to side-on).

    PYTHONPATH=src .venv/bin/python benchmarks/people_box_height.py --threads 1 \
        --data RENDERED_VAL_CREW_TOW_BOW RENDERED_VAL_CREW_WAIST ...
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
from people_tiles import REPO, match_boxes, shipped_stage_and_datasets
from scipy.optimize import nnls

from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from patriot.geometry.ground_point import ends_inside_image
from patriot.geometry.person_height import PersonHeightGate
from patriot.io import write_json
from patriot.pipelines.runner import load_images

WHOLE_PX = 1.5  # the visible box within this of the whole mesh's box on every edge: not cut
IOU_FALSE_BOX = 0.1  # a detected box overlapping no labelled person this much is a false box
HEIGHT_BINS_PX = (0.0, 10.0, 20.0, 40.0, 80.0, float("inf"))
TOLERANCES = (2.0, 2.5, 3.0, 4.0)


@dataclass
class TruePersonBox:
    """One whole labelled person box and its detection: heights in px (expected: an upright body
    at the box's foot ray), the detector's score."""

    dataset: str
    camera: str
    truth_px: float
    detected_px: float
    expected_at_truth_px: float
    expected_at_detected_px: float
    expected_side_on_at_detected_px: float
    detected_box: list[float]
    score: float


@dataclass
class FalsePersonBox:
    """One detected box that overlaps no labelled person: its height, the expected height at its
    foot ray (NaN: the ray misses the deck), its score and box."""

    dataset: str
    camera: str
    detected_px: float
    expected_px: float
    expected_side_on_px: float
    score: float
    box: list[float]


def whole(truth_box, camera) -> bool:
    """Whether a labelled box shows the whole person: top and bottom inside the image, no edge cut."""
    ends = ends_inside_image(truth_box.bbox, camera)
    cut = truth_box.amodal is not None and np.any(np.abs(truth_box.bbox - truth_box.amodal) > WHOLE_PX)
    return bool(ends.top and ends.bottom and not cut)


def collect(dataset: RenderedDataset, stage, gate: PersonHeightGate, iou: float):
    """(true person boxes, false boxes) of every camera frame of ``dataset``."""
    true_rows, false_rows = [], []
    name = dataset.root.name
    for frame_set in dataset.frames():
        found = stage(load_images(frame_set.image_paths))
        for camera_name, detections in found.items():
            camera = dataset.camera_by_name[camera_name]
            people = [b for b in frame_set.boxes if b.camera == camera_name and b.class_name == "person"]
            truth = np.array([b.bbox for b in people], float).reshape(-1, 4)
            hit, column = match_boxes(truth, detections.boxes, iou)
            for box, ok, j in zip(people, hit, column, strict=True):
                if not ok or not whole(box, camera):
                    continue
                detected = detections.boxes[j]
                expected = gate.expected(camera, np.stack([box.bbox, detected]))
                side_on = gate.expected(camera, detected, gate.body_radius_m)
                true_rows.append(
                    TruePersonBox(
                        name,
                        camera_name,
                        float(box.bbox[3] - box.bbox[1]),
                        float(detected[3] - detected[1]),
                        float(expected[0]),
                        float(expected[1]),
                        float(side_on[0]),
                        [round(float(v), 1) for v in detected],
                        float(detections.confidence[j]),
                    )
                )
            loose, _ = match_boxes(detections.boxes, truth, IOU_FALSE_BOX)
            for j in np.flatnonzero(~loose):
                box = detections.boxes[j]
                false_rows.append(
                    FalsePersonBox(
                        name,
                        camera_name,
                        float(box[3] - box[1]),
                        float(gate.expected(camera, box)[0]),
                        float(gate.expected(camera, box, gate.body_radius_m)[0]),
                        float(detections.confidence[j]),
                        [round(float(v), 1) for v in box],
                    )
                )
    return true_rows, false_rows


def robust(values: np.ndarray) -> dict[str, float | int | None]:
    """Count, median and robust σ (1.4826 × MAD) of ``values``."""
    values = values[np.isfinite(values)]
    if len(values) == 0:
        return {"count": 0, "median_px": None, "sigma_px": None}
    median = float(np.median(values))
    return {
        "count": len(values),
        "median_px": round(median, 3),
        "sigma_px": round(float(1.4826 * np.median(np.abs(values - median))), 3),
    }


def binned(rows: list[TruePersonBox]) -> list[dict[str, object]]:
    """Per truth-height bin: the three residuals (module docstring) summarised."""
    out = []
    truth = np.array([r.truth_px for r in rows])
    residuals = {
        "detector": np.array([r.detected_px - r.truth_px for r in rows]),
        "model": np.array([r.truth_px - r.expected_at_truth_px for r in rows]),
        "gate": np.array([r.detected_px - r.expected_at_detected_px for r in rows]),
    }
    expected = np.array([r.expected_at_detected_px for r in rows])
    for low, high in itertools.pairwise(HEIGHT_BINS_PX):
        inside = (truth >= low) & (truth < high)
        if not inside.any():
            continue
        out.append(
            {
                "truth_height_px": [low, None if np.isinf(high) else high],
                "expected_height_median_px": round(float(np.nanmedian(expected[inside])), 2),
                **{key: robust(value[inside]) for key, value in residuals.items()},
            }
        )
    return out


def fit_sigma(bins: list[dict[str, object]], gate: PersonHeightGate) -> PersonHeightGate:
    """The gate with ``box_sigma_px`` and ``box_sigma_fraction`` fitted to the bins' ``gate`` σ
    (module docstring)."""
    usable = [b for b in bins if b["gate"]["count"] >= 3]
    if not usable:
        raise PatriotError("too few matched person boxes to fit the box-height error")
    h = np.array([b["expected_height_median_px"] for b in usable])
    sigma2 = np.array([b["gate"]["sigma_px"] ** 2 for b in usable])
    weight = np.sqrt(np.array([b["gate"]["count"] for b in usable], float))
    (a2, c2), _ = nnls(np.column_stack([np.ones_like(h), h**2]) * weight[:, None], sigma2 * weight)
    body = (gate.height_sigma_m / gate.height_m) ** 2
    return replace(
        gate, box_sigma_px=float(np.sqrt(a2)), box_sigma_fraction=float(np.sqrt(max(c2 - body, 0.0)))
    )


def passes(gate: PersonHeightGate, row: TruePersonBox) -> bool:
    """Whether ``gate`` passes one true person's detected box."""
    narrow, wide = row.expected_at_detected_px, row.expected_side_on_at_detected_px
    z = gate.z_from_heights(
        np.array([row.detected_px]), np.array([min(narrow, wide)]), np.array([max(narrow, wide)])
    )
    return bool(abs(float(z[0])) <= gate.tolerance_sigma)


def pass_rates(gate: PersonHeightGate, true_rows, false_rows) -> list[dict[str, object]]:
    """Share of true and of false boxes within each tolerance of ``TOLERANCES`` of the expected
    range (the body facing the camera to side-on, :meth:`PersonHeightGate.z_from_heights`)."""

    def z(height, narrow, wide) -> np.ndarray:
        narrow, wide = np.array(narrow, float), np.array(wide, float)
        return gate.z_from_heights(
            np.array(height, float), np.minimum(narrow, wide), np.maximum(narrow, wide)
        )

    true_z = z(
        [r.detected_px for r in true_rows],
        [r.expected_at_detected_px for r in true_rows],
        [r.expected_side_on_at_detected_px for r in true_rows],
    )
    false_z = z(
        [r.detected_px for r in false_rows],
        [r.expected_px for r in false_rows],
        [r.expected_side_on_px for r in false_rows],
    )
    rows = []
    for k in TOLERANCES:
        rows.append(
            {
                "tolerance_sigma": k,
                "true_boxes_passed_pct": round(100.0 * float(np.mean(np.abs(true_z) <= k)), 2)
                if len(true_z)
                else None,
                "false_boxes_passed_pct": round(100.0 * float(np.mean(np.abs(false_z) <= k)), 2)
                if len(false_z)
                else None,
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, nargs="+", required=True, help="rendered validation datasets")
    parser.add_argument("--iou", type=float, default=0.3, help="IoU a detection needs (default 0.3)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks/results/people_box_height.json")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        stage, datasets = shipped_stage_and_datasets(args.device, args.data)
    except PatriotError as error:
        print(f"benchmarks/people_box_height.py: {error}", file=sys.stderr)
        return 2
    shipped = PersonHeightGate()
    by_size: dict[str, tuple[list, list]] = {}
    summaries = []
    for dataset in datasets:
        true_rows, false_rows = collect(dataset, stage, shipped, args.iou)
        size = f"{dataset.cameras[0].width}x{dataset.cameras[0].height}"
        by_size.setdefault(size, ([], []))
        by_size[size][0].extend(true_rows)
        by_size[size][1].extend(false_rows)
        summaries.append(
            {
                "dataset": dataset.root.name,
                "image_size": size,
                "time_steps": len(dataset),
                "cameras": sorted(dataset.camera_by_name),
                "whole_true_boxes_matched": len(true_rows),
                "false_boxes": len(false_rows),
            }
        )
        print(json.dumps(summaries[-1]), flush=True)
    sizes = {}
    try:
        for size, (true_rows, false_rows) in sorted(by_size.items()):
            bins = binned(true_rows)
            fitted = fit_sigma(bins, shipped)
            sizes[size] = {
                "bins": bins,
                "fitted": {
                    "box_sigma_px": round(fitted.box_sigma_px, 3),
                    "box_sigma_fraction": round(fitted.box_sigma_fraction, 4),
                },
                "fitted_gate_pass": pass_rates(fitted, true_rows, false_rows),
                "shipped_gate_pass": pass_rates(shipped, true_rows, false_rows),
                "false_boxes": [asdict(r) for r in false_rows],
                "true_boxes_outside_shipped_gate": [asdict(r) for r in true_rows if not passes(shipped, r)],
            }
            print(json.dumps({size: {k: v for k, v in sizes[size].items() if "boxes" not in k}}), flush=True)
    except PatriotError as error:
        print(f"benchmarks/people_box_height.py: {error}", file=sys.stderr)
        return 2
    result = {
        "machine": {"cpus": os.cpu_count(), "threads": args.threads, "device": args.device},
        "people_score_threshold": stage.score_threshold,
        "iou": args.iou,
        "shipped_gate": asdict(shipped),
        "datasets": summaries,
        "by_image_size": sizes,
    }
    write_json(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
