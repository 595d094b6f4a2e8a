"""Benchmark: the outline refinement when the aircraft is not the mesh it fits.

Renders ``--scenario`` (default benchmarks/scenarios/airframe-mismatch.json: two F/A-18s with
perturbed airframes — part scales 2–4 % off, stores, antennas, chocks; a validation scenario) at
``--scale``, solves each time step with the oracle pipeline (true visible keypoints + 0.5 px noise,
:class:`~patriot.pipelines.oracle.OraclePipeline`) and refines its aircraft poses against the
images (:class:`~patriot.pipelines.outline.OutlineRefiner`, as a pipeline's ``outline=True`` does
after the keypoint solve), in these cases:

- ``keypoints``: the oracle's poses, no outline stage;
- ``outline_nominal``: refined with each type's nominal mesh (what a deployed system has);
- ``outline_true``: refined with each aircraft's own (perturbed) mesh, as rendered;
- ``outline_nominal_no_check``: the nominal mesh with the shape-mismatch check off
  (``max_median_residual_px=None``), i.e. every supported fit kept;
- ``outline_small8``: each type's mesh scaled down 8 % on every axis, a grossly wrong model, with
  the check on (how often it falls back) and ``outline_small8_no_check`` without.

Reports per case the position (m) and heading (°) errors against the truth (median, p95, max),
the share of aircraft-steps the outline changed, and how often the mismatch check fell back to
the keypoint pose. Prints JSON and writes it atomically to ``--out``. Not run in CI.

    PYTHONPATH=src .venv/bin/python benchmarks/outline_mismatch.py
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    parser.add_argument("--scale", type=float, default=0.5)
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "outline_mismatch.json")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    scenario = load_scenario(args.scenario)
    aircraft = set(aircraft_classes())
    oracle = OraclePipeline(noise_px=0.5, seed=0)
    cases = {
        "outline_nominal": OutlineRefiner(OutlineConfig(workers=1)),
        "outline_true": OutlineRefiner(OutlineConfig(workers=1), models=true_models(scenario)),
        "outline_nominal_no_check": OutlineRefiner(OutlineConfig(workers=1, max_median_residual_px=None)),
        "outline_small8": OutlineRefiner(OutlineConfig(workers=1), models=scaled_models(0.92)),
        "outline_small8_no_check": OutlineRefiner(
            OutlineConfig(workers=1, max_median_residual_px=None), models=scaled_models(0.92)
        ),
    }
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
            estimate = oracle.process(frame_set, cameras)
            poses = matched(estimate.poses, truth)
            if not poses:
                continue
            steps += 1
            images = load_images(frame_set.image_paths)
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
        "time_steps": steps,
        "aircraft_steps": len(errors["keypoints"]),
        "airframes": {a.id: a.airframe.record() for a in scenario.assets if a.airframe is not None},
        "cases": {
            name: {
                **_summary(rows),
                **(
                    {"refined": changed[name], "mismatch_fallbacks": fallbacks[name]} if name in cases else {}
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
