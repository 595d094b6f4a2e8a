"""Benchmark: the outline refinement when the aircraft is not the mesh it fits.

Renders ``--scenario`` (default benchmarks/scenarios/airframe-mismatch.json: two F/A-18s with
perturbed airframes — part scales 2–4 % off, stores, antennas, chocks; a validation scenario) at
``--scale``, solves each time step with the ``--starts`` pipeline (``oracle``: true visible
keypoints + 0.5 px noise, :class:`~patriot.pipelines.oracle.OraclePipeline`; ``hrnet``: the
built-in HRNet network's keypoints, as a deployed system has them) and refines its aircraft poses
against the images (:class:`~patriot.pipelines.outline.OutlineRefiner`, as a pipeline's
``outline=True`` does after the keypoint solve, the information combination with the keypoint
pose included), in these cases:

- ``keypoints``: the keypoint poses, no outline stage;
- ``outline_nominal``: refined with each type's nominal mesh and the default settings (what a
  deployed system has);
- ``outline_nominal_fixed_scale``: the nominal mesh with its scales held at 1
  (``scale_prior_sigma=None``);
- ``outline_nominal_scale_sigma_S``: the nominal mesh with its length and span scales fitted
  under the prior N(1, S²), for each S of ``--sigmas``;
- ``outline_true``: refined with each aircraft's own (perturbed) mesh, as rendered, scales held;
- ``outline_nominal_no_check``: the default settings with the shape-mismatch check off
  (``max_median_residual_px=None``), i.e. every supported fit kept;
- ``outline_small8``: each type's mesh scaled down 8 % on every axis, a grossly wrong model, with
  the check on (how often it falls back) and ``outline_small8_no_check`` without.

Reports per case the position (m) and heading (°) errors against the truth (median, p95, max),
the share of aircraft-steps the outline changed, how often the mismatch check fell back to the
keypoint pose, and where the scales are fitted, the fitted scales' errors against each
airframe's truth (median |Δ| of the length and span scale over every scale fit kept; the
scales are the fitted model's, so for the 8 %-small model they are not the airframe's). Prints JSON and writes it atomically
to ``--out``. Not run in CI.

    PYTHONPATH=src .venv/bin/python benchmarks/outline_mismatch.py
    PYTHONPATH=src .venv/bin/python benchmarks/outline_mismatch.py --starts hrnet \
        --out benchmarks/results/outline_mismatch_hrnet.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from patriot.assets import aircraft_classes
from patriot.data.rendered import RenderedDataset
from patriot.geometry.outline import OutlineModel, mesh_edge_points
from patriot.io import write_json
from patriot.pipelines.oracle import OraclePipeline
from patriot.pipelines.outline import OutlineConfig, OutlineRefiner
from patriot.pipelines.runner import load_images
from patriot.records import DeckPose, wrap_deg
from patriot.synth.dataset import RenderOptions, render_scenario
from patriot.synth.meshes import asset_mesh
from patriot.synth.meshes.airframe import Airframe
from patriot.synth.scenario import load_scenario

ROOT = Path(__file__).resolve().parent
DEFAULT_SCENARIO = ROOT / "scenarios" / "airframe-mismatch.json"


def true_models(scenario) -> callable:
    """An outline-model source giving each aircraft (by asset id) its rendered, perturbed mesh."""
    airframes = {a.id: a for a in scenario.assets if a.is_aircraft}
    cache: dict[tuple[str, str], OutlineModel] = {}

    def models(pose: DeckPose, wings: str) -> OutlineModel:
        asset = airframes[pose.id]
        key = (pose.id, wings)
        if key not in cache:
            mesh = asset_mesh(asset.class_name, wings, asset.side_number, asset.airframe)
            triangles = mesh.positions.astype(float).reshape(-1, 3, 3)
            cache[key] = OutlineModel(triangles, mesh_edge_points(triangles))
        return cache[key]

    return models


def scaled_models(factor: float) -> callable:
    """An outline-model source giving each type's nominal mesh scaled by ``factor`` on every axis."""
    cache: dict[tuple[str, str], OutlineModel] = {}

    def models(pose: DeckPose, wings: str) -> OutlineModel:
        key = (pose.class_name, wings)
        if key not in cache:
            airframe = Airframe(factor, factor, factor)
            triangles = asset_mesh(pose.class_name, wings, None, airframe).positions.astype(float)
            triangles = triangles.reshape(-1, 3, 3)
            cache[key] = OutlineModel(triangles, mesh_edge_points(triangles))
        return cache[key]

    return models


def matched(poses: list[DeckPose], truth: dict[str, DeckPose], gate_m: float = 5.0) -> list[DeckPose]:
    """The aircraft poses named by the nearest true aircraft within ``gate_m`` (the oracle's poses
    carry no id); poses with none left out."""
    out = []
    for pose in poses:
        if not truth:
            break
        nearest = min(truth.values(), key=lambda t: math.hypot(pose.x - t.x, pose.y - t.y))
        if math.hypot(pose.x - nearest.x, pose.y - nearest.y) <= gate_m:
            out.append(replace(pose, id=nearest.id))
    return out


def _errors(poses: list[DeckPose], truth: dict[str, DeckPose]) -> list[tuple[float, float]]:
    out = []
    for p in poses:
        t = truth[p.id]
        out.append((math.hypot(p.x - t.x, p.y - t.y), abs(wrap_deg(p.yaw_deg - t.yaw_deg))))
    return out


def _summary(errors: list[tuple[float, float]]) -> dict[str, float]:
    distance, yaw = np.array(errors).T
    return {
        "in_spec_pct": round(float(np.mean((distance < 1.0) & (yaw < 0.5)) * 100), 1),
        "median_m": round(float(np.median(distance)), 4),
        "p95_m": round(float(np.percentile(distance, 95)), 4),
        "max_m": round(float(np.max(distance)), 4),
        "median_deg": round(float(np.median(yaw)), 3),
        "p95_deg": round(float(np.percentile(yaw, 95)), 3),
        "max_deg": round(float(np.max(yaw)), 3),
    }


class RecordingRefiner(OutlineRefiner):
    """An :class:`OutlineRefiner` that keeps the fitted scales of the fits it trusted, by the
    start pose's asset id: ``scales[id]`` a list of (length scale, span scale)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.scales: dict[str, list[tuple[float, float]]] = {}

    def _trusted_fit(self, start, views, wings, scales=True):
        fit = super()._trusted_fit(start, views, wings, scales)
        if fit is not None and fit.scale_covariance is not None:
            self.scales.setdefault(start.id, []).append((fit.length_scale, fit.span_scale))
        return fit


def _cases(scenario, sigmas: list[float]) -> dict[str, OutlineRefiner]:
    cases = {
        "outline_nominal": RecordingRefiner(OutlineConfig(workers=1)),
        "outline_nominal_fixed_scale": OutlineRefiner(OutlineConfig(workers=1, scale_prior_sigma=None)),
    }
    for sigma in sigmas:
        cases[f"outline_nominal_scale_sigma_{sigma:g}"] = RecordingRefiner(
            OutlineConfig(workers=1, scale_prior_sigma=sigma)
        )
    fixed = OutlineConfig(workers=1, scale_prior_sigma=None)
    cases["outline_true"] = OutlineRefiner(fixed, models=true_models(scenario))
    cases["outline_nominal_no_check"] = RecordingRefiner(
        OutlineConfig(workers=1, max_median_residual_px=None)
    )
    cases["outline_small8"] = RecordingRefiner(OutlineConfig(workers=1), models=scaled_models(0.92))
    cases["outline_small8_no_check"] = RecordingRefiner(
        OutlineConfig(workers=1, max_median_residual_px=None), models=scaled_models(0.92)
    )
    return cases


def _keypoint_pipeline(starts: str):
    if starts == "oracle":
        return OraclePipeline(noise_px=0.5, seed=0)
    from patriot.choices import DEFAULT_SOLVER
    from patriot.pipelines.registry import build_pipeline

    return build_pipeline(starts, solver=DEFAULT_SOLVER, outline=False, seed=0)


def _scale_errors(refiner: OutlineRefiner, scenario) -> dict[str, float] | None:
    """Median |fitted − true| of the length and span scales over the refiner's trusted fits."""
    scales = getattr(refiner, "scales", None)
    if not scales:
        return None
    truth = {a.id: a.airframe for a in scenario.assets if a.airframe is not None}
    length, span = [], []
    for asset_id, fitted in scales.items():
        true = truth.get(asset_id)
        if true is None:
            continue
        length += [abs(f[0] - true.length_scale) for f in fitted]
        span += [abs(f[1] - true.span_scale) for f in fitted]
    if not length:
        return None
    return {
        "fits": len(length),
        "length_scale_median_abs_error": round(float(np.median(length)), 4),
        "span_scale_median_abs_error": round(float(np.median(span)), 4),
        "fitted": {
            asset_id: {
                "length_scale_median": round(float(np.median([f[0] for f in fitted])), 4),
                "span_scale_median": round(float(np.median([f[1] for f in fitted])), 4),
            }
            for asset_id, fitted in sorted(scales.items())
        },
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    parser.add_argument("--scale", type=float, default=0.5)
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--starts", choices=("oracle", "hrnet"), default="oracle")
    parser.add_argument("--sigmas", type=float, nargs="*", default=[0.01, 0.02, 0.03, 0.05])
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "outline_mismatch.json")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    scenario = load_scenario(args.scenario)
    aircraft = set(aircraft_classes())
    pipeline = _keypoint_pipeline(args.starts)
    cases = _cases(scenario, args.sigmas)
    errors: dict[str, list] = {"keypoints": [], **{name: [] for name in cases}}
    changed = {name: 0 for name in cases}
    fallbacks = {name: 0 for name in cases}
    steps = 0
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = Path(tmp) / "render"
        render_scenario(
            scenario, out_dir, RenderOptions(scale=args.scale, max_frames=args.frames, progress=False)
        )
        dataset = RenderedDataset(out_dir)
        cameras = dataset.camera_by_name
        for frame_set in dataset.frames()[: args.frames]:
            truth = {a.id: a for a in frame_set.truth.assets if a.class_name in aircraft}
            images = load_images(frame_set.image_paths)
            estimate = pipeline.process(frame_set, cameras, images)
            poses = matched(
                [p for p in estimate.poses if p.class_name in aircraft and p.yaw_deg is not None], truth
            )
            if not poses:
                continue
            steps += 1
            errors["keypoints"] += _errors(poses, truth)
            for name, refiner in cases.items():
                refined = refiner.refine(poses, images, cameras).poses
                errors[name] += _errors(refined, truth)
                changed[name] += sum(
                    1 for a, b in zip(poses, refined, strict=True) if (a.x, a.y) != (b.x, b.y)
                )
                fallbacks[name] += sum(1 for p in refined if p.outline == "mismatch")
    result = {
        "scenario": str(
            args.scenario.relative_to(ROOT.parent) if args.scenario.is_absolute() else args.scenario
        ),
        "scale": args.scale,
        "starts": args.starts,
        "time_steps": steps,
        "aircraft_steps": len(errors["keypoints"]),
        "airframes": {a.id: a.airframe.record() for a in scenario.assets if a.airframe is not None},
        "cases": {
            name: {
                **_summary(rows),
                **(
                    {"refined": changed[name], "mismatch_fallbacks": fallbacks[name]} if name in cases else {}
                ),
                **(
                    {"scales": found}
                    if name in cases and (found := _scale_errors(cases[name], scenario))
                    else {}
                ),
            }
            for name, rows in errors.items()
        },
        "seconds": round(time.perf_counter() - start, 1),
    }
    text = json.dumps(result, indent=1)
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
