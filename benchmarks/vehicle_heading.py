"""Benchmark of the vehicles' heading (``patriot.pipelines.vehicle_heading``) on a rendered clip of
tractors towing, turning, backing up and parked: ``--scenario``, one of the validation scenarios
the heading and front thresholds are chosen on, benchmarks/scenarios/vehicles-towing.json (a sun
at 50°, the default), vehicles-dusk.json (a sun at 7°, other paths and places, and a tractor
that stands, then drives off), vehicles-parked-low.json and vehicles-parked-high.json (tractors, a
spotting dolly and a fuel truck parked at headings all round, under a sun at 7° and at 62°).

The oracle pipeline's labelled boxes (edge noise ``--noise-px``) of every time step, fused per
vehicle, then each vehicle's heading fitted five ways:

- ``outline``: the ``joint`` pose refined by the outline fit with the class's mesh in every camera
  that boxes it (:mod:`patriot.pipelines.vehicle_outline`, the pipelines' default);
- ``joint``: the class mesh's convex hull fitted to every camera's box at once;
- ``largest_view``: the same fit on the camera with the largest box alone (what one camera tells);
- ``joint_fused_position``: the joint fit's axis, the per-camera positions' fusion as position;
- ``joint_cuboid``: the joint fit with a plain cuboid of the class's size for the body.

Per way: over the truth vehicles' time steps, the share where the fused pose is within 1 m and its
**axis** within 5° (yaw modulo 180°), the share with an axis reported at all, and the median axis
error; for ``outline``, also the share of time steps whose front it names, right and wrong. Then,
with the default tracker (which picks the front from the motion where a pose gives an axis only),
fed the ``joint`` poses and the ``outline`` poses, the share of time steps where the tracked
vehicle is within 1 m and its **heading** within 5°, per vehicle too, and the share whose heading
points the wrong way (more than 90° off). The tracker's front rule
(:mod:`patriot.tracking.vehicle_front`) is also run with each of ``--named-evidence`` (how far the
evidence for one end must lead before a vehicle that has never moved takes it) on the ``outline``
poses: ``named_evidence_sweep``, where its threshold is chosen; and the outline fit with each of
``--front-margin`` (the step's least evidence to name a front), with the default tracker:
``front_margin_sweep``; with each of ``--front-margin-sigmas`` (how many times its sampling noise
a step's margin must also be), with the default tracker: ``front_margin_sigmas_sweep`` (with
per step and tracked the steps whose front is named wrong); and with each of ``--min-px-per-m`` (the pixels a metre a vehicle must
span in its finest camera to be fitted, fewer: the ``joint`` pose stands), per frame and tracked:
``min_px_per_m_sweep``, with the per-frame axis and front of the ``outline`` way by its vehicle's
pixels a metre (``outline_by_px_per_m``), where the size gate is chosen (on a render of a
validation scenario at a small ``--scale``).
Prints JSON and writes it atomically to ``--out``. Not run in CI.

    PYTHONPATH=src .venv/bin/python benchmarks/vehicle_heading.py \\
        --out benchmarks/results/vehicle_heading.json
    PYTHONPATH=src .venv/bin/python benchmarks/vehicle_heading.py \\
        --scenario benchmarks/scenarios/vehicles-dusk.json --out benchmarks/results/vehicle_heading_dusk.json
    patriot render benchmarks/scenarios/vehicles-parked-low.json --out /tmp/parked-low --scale 0.5
    PYTHONPATH=src .venv/bin/python benchmarks/vehicle_heading.py \
        --scenario benchmarks/scenarios/vehicles-parked-low.json --data /tmp/parked-low \
        --out benchmarks/results/vehicle_heading_parked_low.json  # --noise-px 1: ..._low_1px.json

and the same for ``vehicles-parked-high.json``; at ``--scale 0.25`` into
``vehicle_size_parked_{low,high}_quarter.json``. The sweeps' flags for the committed files:
``--named-evidence 0.02 0.05 0.1 0.2 0.4 --front-margin 0.0 0.02 0.05 --min-px-per-m 0 6 7 8 9 10``
(and the default ``--front-margin-sigmas``).

``--data``: an existing render of the scenario instead of rendering it (into a temporary folder,
``--scale`` of full size, ``--cameras``; the committed moving-vehicle files are of such renders,
the parked ones of all 7 cameras). The outline fits are run on every vehicle, the size gate
applied after (``outline_step_median_ms`` includes the fits the gate then drops).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from patriot.data.rendered import RenderedDataset
from patriot.geometry.ground_point import cuboid_corners
from patriot.geometry.vehicle_heading import axis_difference, fit_vehicle_views
from patriot.io import write_json
from patriot.pipelines.ground_assets import VEHICLE_SIZES
from patriot.pipelines.oracle import OraclePipeline
from patriot.pipelines.runner import default_tracker
from patriot.pipelines.vehicle_heading import HeadingConfig, camera_views, vehicle_hull
from patriot.pipelines.vehicle_outline import VehicleOutlineConfig, fit_vehicles, refined_pose
from patriot.records import DeckPose, wrap_deg
from patriot.tracking.roles import CrewTracker

SCENARIO = Path(__file__).resolve().parent / "scenarios" / "vehicles-towing.json"
WAYS = ("outline", "joint", "largest_view", "joint_fused_position", "joint_cuboid")
TRACKED = ("joint", "outline")


def render(scenario: Path, out: Path, scale: float, cameras: list[str]) -> None:
    command = [sys.executable, "-m", "patriot", "render", str(scenario), "--out", str(out)]
    command += ["--scale", str(scale), "--quiet", "--cameras", *cameras]
    subprocess.run(command, check=True)


def matched(truth: list[DeckPose], estimates: list[DeckPose], gate_m: float = 5.0) -> dict[str, DeckPose]:
    """Truth id → its estimate (Hungarian on planar distance, within ``gate_m``)."""
    if not truth or not estimates:
        return {}
    cost = np.array([[math.hypot(e.x - t.x, e.y - t.y) for e in estimates] for t in truth])
    rows, cols = linear_sum_assignment(np.where(cost <= gate_m, cost, 1e6))
    return {truth[r].id: estimates[c] for r, c in zip(rows, cols, strict=True) if cost[r, c] <= gate_m}


def position_and_axis_errors(pose: DeckPose, true: DeckPose) -> tuple[float, float]:
    """(planar distance m, axis error °; NaN where ``pose`` has no heading) of ``pose`` to ``true``."""
    if pose.yaw_deg is None:
        axis = math.nan
    else:
        axis = math.degrees(axis_difference(math.radians(pose.yaw_deg), math.radians(true.yaw_deg)))
    return math.hypot(pose.x - true.x, pose.y - true.y), axis


def way_poses(pose: DeckPose, camera_poses, cameras, config: HeadingConfig) -> dict[str, DeckPose]:
    """The fused vehicle ``pose`` (position only) with its heading axis by each of :data:`WAYS`
    (``yaw_deg`` None where not known)."""
    views = camera_views(pose, camera_poses, cameras)
    largest = (
        [max(views, key=lambda v: float((v.box[2] - v.box[0]) * (v.box[3] - v.box[1])))] if views else []
    )
    hull = vehicle_hull(pose.class_name)
    cuboid = cuboid_corners(0.0, 0.0, 0.0, VEHICLE_SIZES[pose.class_name])
    out = {}
    ways = (("joint", views, hull), ("largest_view", largest, hull), ("joint_cuboid", views, cuboid))
    for name, chosen, body in ways:
        fit = fit_vehicle_views(chosen, body, np.array([pose.x, pose.y])) if chosen else None
        if fit is None or not fit.axis_known(config.max_axis_sigma_deg, config.min_rival_gap):
            out[name] = replace(pose, yaw_deg=None)
            if name == "joint":
                out["joint_fused_position"] = out[name]
            continue
        covariance = fit.covariance.copy()
        yaw = math.degrees(fit.axis_rad)
        out[name] = replace(
            pose, x=float(fit.xy[0]), y=float(fit.xy[1]), yaw_deg=yaw, covariance=covariance, yaw_axis=True
        )
        if name == "joint":
            out["joint_fused_position"] = replace(pose, yaw_deg=yaw, yaw_axis=True)
    return out


def fronts(poses: list[tuple[DeckPose, DeckPose]], steps: int) -> dict[str, float | None]:
    """Shares (%) of ``steps`` truth time steps whose (estimate, truth) pair names the front
    (a heading, not an axis): within 90° of the truth's heading (right) or beyond (wrong)."""
    named = [(p, t) for p, t in poses if p.yaw_deg is not None and not p.yaw_axis]
    right = sum(abs(wrap_deg(p.yaw_deg - t.yaw_deg)) < 90.0 for p, t in named)
    return {
        "front_right_pct": round(100.0 * right / steps, 1) if steps else None,
        "front_wrong_pct": round(100.0 * (len(named) - right) / steps, 1) if steps else None,
    }


def summary(
    errors: list[tuple[float, float]], steps: int, reversed_share: bool = False
) -> dict[str, float | int | None]:
    """Shares (%) of ``steps`` truth time steps: within 1 m and 5°, with a heading at all (and,
    ``reversed_share``, with one more than 90° off: the wrong end in front)."""
    within = sum(d < 1.0 and a < 5.0 for d, a in errors)
    angles = [a for _, a in errors if math.isfinite(a)]
    out: dict[str, float | int | None] = {
        "steps": steps,
        "within_1m_5deg_pct": round(100.0 * within / steps, 1) if steps else None,
        "heading_reported_pct": round(100.0 * len(angles) / steps, 1) if steps else None,
        "median_deg": round(float(np.median(angles)), 2) if angles else None,
        "p95_deg": round(float(np.percentile(angles, 95)), 2) if angles else None,
    }
    if reversed_share:
        wrong_end = sum(a > 90.0 for a in angles)
        out["wrong_end_pct"] = round(100.0 * wrong_end / steps, 1) if steps else None
    return out


def points_table(
    rows: list[tuple[float, float, float, bool | None]], edges=(0, 4, 6, 7, 8, 9, 10, 12, 16)
) -> dict:
    """Per bin of pixels a metre (``edges``, the last open) of the matched ``outline`` poses
    (pixels a metre, distance, axis error, front right / wrong / None: not named): their count,
    the shares (%) with an axis within 5° and with the front named right and wrong, and the
    median axis error (degrees)."""
    out = {}
    for low, high in zip(edges, (*edges[1:], math.inf), strict=True):
        chosen = [(a, right) for n, _, a, right in rows if low <= n < high]
        angles = [a for a, _ in chosen if math.isfinite(a)]
        total = len(chosen)

        def share(k: int, total: int = total) -> float | None:
            return round(100.0 * k / total, 1) if total else None

        out[f"{low}-{high}"] = {
            "steps": len(chosen),
            "axis_within_5deg_pct": share(sum(a < 5.0 for a in angles)),
            "front_right_pct": share(sum(right is True for _, right in chosen)),
            "front_wrong_pct": share(sum(right is False for _, right in chosen)),
            "median_deg": round(float(np.median(angles)), 2) if angles else None,
        }
    return out


def front_tracker(named_evidence: float) -> CrewTracker:
    """The default tracker with the front rule's ``named_evidence`` set."""
    config = default_tracker().config
    return CrewTracker(replace(config, front=replace(config.front, named_evidence=named_evidence)))


def tracked_summary(errors: dict[str, list[tuple[float, float]]], steps: dict[str, int]) -> dict:
    """:func:`summary` of the tracked vehicles' errors (truth id → per step), over all and per
    vehicle (``steps``: truth id → its time steps)."""
    return {
        "all": summary([e for per in errors.values() for e in per], sum(steps.values()), True),
        "per_vehicle": {
            name: summary(errors.get(name, []), count, True) for name, count in sorted(steps.items())
        },
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=SCENARIO, help="the scenario (default: %(default)s)")
    parser.add_argument("--data", type=Path, help="an existing render of the scenario")
    parser.add_argument("--scale", type=float, default=1.0)
    parser.add_argument("--cameras", nargs="+", default=["pano_1", "pano_2", "fixed_fwd"])
    parser.add_argument("--noise-px", type=float, default=0.5)
    parser.add_argument("--max-axis-sigma-deg", type=float, default=HeadingConfig().max_axis_sigma_deg)
    parser.add_argument("--min-rival-gap", type=float, default=HeadingConfig().min_rival_gap)
    parser.add_argument(
        "--named-evidence",
        type=float,
        nargs="+",
        default=[0.02, 0.05, 0.1, 0.2, 0.4, 0.8],
        help="the front rule's sweep",
    )
    parser.add_argument(
        "--front-margin", type=float, nargs="+", default=[0.0, 0.01, 0.02, 0.05], help="the fit's sweep"
    )
    parser.add_argument(
        "--front-margin-sigmas",
        type=float,
        nargs="+",
        default=[0.0, 1.0, 1.5, 2.0, 3.0],
        help="the fit's noise-bound sweep",
    )
    parser.add_argument(
        "--min-px-per-m",
        type=float,
        nargs="+",
        default=[0.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0],
        help="the size gate's sweep",
    )
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    if not args.scenario.is_file():
        raise SystemExit(f"vehicle_heading: no scenario file {args.scenario}")
    if any(not n > 0 for n in args.named_evidence):
        raise SystemExit("vehicle_heading: --named-evidence must be > 0")
    if any(not z >= 0 for z in args.front_margin_sigmas):
        raise SystemExit("vehicle_heading: --front-margin-sigmas must be >= 0")
    if any(not m >= 0 for m in args.front_margin):
        raise SystemExit("vehicle_heading: --front-margin must be >= 0")
    if any(not g >= 0 for g in args.min_px_per_m):
        raise SystemExit("vehicle_heading: --min-px-per-m must be >= 0")
    config = HeadingConfig(max_axis_sigma_deg=args.max_axis_sigma_deg, min_rival_gap=args.min_rival_gap)
    with tempfile.TemporaryDirectory() as scratch:
        data = args.data
        if data is None:
            data = Path(scratch) / "render"
            render(args.scenario, data, args.scale, args.cameras)
        dataset = RenderedDataset(data)
        cameras = dataset.camera_by_name
        pipeline = OraclePipeline(noise_px=args.noise_px)
        # positions only from the pipeline: the headings are fitted here, each way
        position_only = replace(config, enabled=False)
        outline_config = VehicleOutlineConfig()
        off = replace(outline_config, enabled=False)
        pipeline.ground = replace(
            pipeline.ground,
            config=replace(pipeline.ground.config, heading=position_only, vehicle_outline=off),
        )
        trackers = {way: default_tracker() for way in TRACKED}
        sweep = {n: front_tracker(n) for n in args.named_evidence}
        sweep_errors: dict[float, dict[str, list[tuple[float, float]]]] = {n: {} for n in sweep}
        margins = {m: default_tracker() for m in args.front_margin}
        gates = {g: default_tracker() for g in args.min_px_per_m}
        gate_errors: dict[float, dict[str, list[tuple[float, float]]]] = {g: {} for g in gates}
        gate_frame_errors: dict[float, list[tuple[float, float]]] = {g: [] for g in gates}
        by_points: list[tuple[float, float, float, bool | None]] = []
        margin_errors: dict[float, dict[str, list[tuple[float, float]]]] = {m: {} for m in margins}
        sigmas = {z: default_tracker() for z in args.front_margin_sigmas}
        sigma_errors: dict[float, dict[str, list[tuple[float, float]]]] = {z: {} for z in sigmas}
        sigma_pairs: dict[float, list[tuple[DeckPose, DeckPose]]] = {z: [] for z in sigmas}
        frame_errors = {way: [] for way in WAYS}
        outline_pairs: list[tuple[DeckPose, DeckPose]] = []
        tracked_errors: dict[str, dict[str, list[tuple[float, float]]]] = {way: {} for way in TRACKED}
        steps: dict[str, int] = {}
        seconds, outline_seconds, outline_fits = [], [], []
        for frame_set in dataset.frames():
            start = time.perf_counter()
            estimate = pipeline.process(frame_set, cameras)
            vehicles = [p for p in estimate.poses if p.class_name in VEHICLE_SIZES]
            ways = [way_poses(p, estimate.camera_poses, cameras, config) for p in vehicles]
            others = [p for p in estimate.poses if p.class_name not in VEHICLE_SIZES]
            images = {name: cv2.imread(str(path)) for name, path in frame_set.image_paths.items()}
            boxed = [by_way["joint"] for by_way in ways]
            fitting = time.perf_counter()
            # every vehicle fitted (no size gate), the gate applied below per value
            ungated = replace(outline_config, min_px_per_m=0.0)
            work = fit_vehicles(others + boxed, VEHICLE_SIZES, images, cameras, ungated)
            outline_seconds.append(time.perf_counter() - fitting)
            outline_fits.append(work.fits)
            for index, (by_way, pose) in enumerate(zip(ways, boxed, strict=True)):
                result = work.results.get(len(others) + index)
                resolution = work.px_per_m.get(len(others) + index, 0.0)
                fitted = result is not None and resolution >= outline_config.min_px_per_m
                for margin in margins:
                    config_m = replace(outline_config, front_margin=margin)
                    by_way[f"margin {margin}"] = refined_pose(pose, result, config_m) if fitted else pose
                for z in sigmas:
                    config_z = replace(outline_config, front_margin_sigmas=z)
                    by_way[f"sigmas {z}"] = refined_pose(pose, result, config_z) if fitted else pose
                by_way["outline"] = refined_pose(pose, result, outline_config) if fitted else pose
                by_way["points"] = resolution
                for gate in gates:
                    ok = result is not None and resolution >= gate
                    by_way[f"gate {gate}"] = refined_pose(pose, result, outline_config) if ok else pose
            seconds.append(time.perf_counter() - start)
            truth = [a for a in frame_set.truth.assets if a.class_name in VEHICLE_SIZES]
            for item in truth:
                steps[item.id] = steps.get(item.id, 0) + 1
            for way in WAYS:
                poses = [by_way[way] for by_way in ways]
                for truth_id, pose in matched(truth, poses).items():
                    true = next(t for t in truth if t.id == truth_id)
                    frame_errors[way].append(position_and_axis_errors(pose, true))
                    if way == "outline":
                        outline_pairs.append((pose, true))
                        count = next(b["points"] for b in ways if b["outline"] is pose)
                        named = pose.yaw_deg is not None and not pose.yaw_axis
                        right = abs(wrap_deg(pose.yaw_deg - true.yaw_deg)) < 90.0 if named else None
                        by_points.append((count, *frame_errors[way][-1], right))
            for z in sigmas:
                poses = [by_way[f"sigmas {z}"] for by_way in ways]
                for truth_id, pose in matched(truth, poses).items():
                    sigma_pairs[z].append((pose, next(t for t in truth if t.id == truth_id)))
            for gate in gates:
                poses = [by_way[f"gate {gate}"] for by_way in ways]
                for truth_id, pose in matched(truth, poses).items():
                    true = next(t for t in truth if t.id == truth_id)
                    gate_frame_errors[gate].append(position_and_axis_errors(pose, true))
            runs = [(tracker, way, tracked_errors[way]) for way, tracker in trackers.items()]
            runs += [(tracker, "outline", sweep_errors[n]) for n, tracker in sweep.items()]
            runs += [(tracker, f"margin {m}", margin_errors[m]) for m, tracker in margins.items()]
            runs += [(tracker, f"sigmas {z}", sigma_errors[z]) for z, tracker in sigmas.items()]
            runs += [(tracker, f"gate {g}", gate_errors[g]) for g, tracker in gates.items()]
            for tracker, way, errors_by_vehicle in runs:
                detections = [replace(p) for p in others] + [replace(by_way[way]) for by_way in ways]
                for index, pose in enumerate(detections):
                    pose.id = pose.id or f"D{index}"
                update = tracker.update(frame_set.t, detections)
                tracked = [p for p in update if p.class_name in VEHICLE_SIZES]
                for truth_id, pose in matched(truth, tracked).items():
                    true = next(t for t in truth if t.id == truth_id)
                    heading = math.nan if pose.yaw_deg is None else abs(wrap_deg(pose.yaw_deg - true.yaw_deg))
                    errors_by_vehicle.setdefault(truth_id, []).append(
                        (math.hypot(pose.x - true.x, pose.y - true.y), heading)
                    )
        total = sum(steps.values())
        result = {
            "scenario": args.scenario.name,
            "data": "given"
            if args.data
            else f"rendered at scale {args.scale}, cameras {' '.join(args.cameras)}",
            "image_size": "{}×{}".format(*max((c.width, c.height) for c in cameras.values())),
            "noise_px": args.noise_px,
            "heading_config": {
                "max_axis_sigma_deg": config.max_axis_sigma_deg,
                "min_rival_gap": config.min_rival_gap,
            },
            "front_config": {
                "min_speed_mps": default_tracker().config.front.min_speed_mps,
                "named_evidence": default_tracker().config.front.named_evidence,
                "front_margin": outline_config.front_margin,
                "front_margin_sigmas": outline_config.front_margin_sigmas,
                "min_px_per_m": outline_config.min_px_per_m,
            },
            "frames": len(dataset),
            "step_with_all_fits_median_ms": round(1000 * float(np.median(seconds)), 1),
            "outline_step_median_ms": round(1000 * float(np.median(outline_seconds)), 1),
            "outline_fits_per_step_median": float(np.median(outline_fits)),
            "per_frame_axis": {way: summary(frame_errors[way], total) for way in WAYS},
            "outline_fronts": fronts(outline_pairs, total),
            "tracked": {way: tracked_summary(tracked_errors[way], steps) for way in TRACKED},
            "named_evidence_sweep": {str(n): tracked_summary(sweep_errors[n], steps) for n in sweep},
            "front_margin_sweep": {str(m): tracked_summary(margin_errors[m], steps) for m in margins},
            "front_margin_sigmas_sweep": {
                str(z): {
                    "per_frame_fronts": fronts(sigma_pairs[z], total),
                    "tracked": tracked_summary(sigma_errors[z], steps),
                }
                for z in sigmas
            },
            "min_px_per_m_sweep": {
                str(g): {
                    "per_frame_axis": summary(gate_frame_errors[g], total),
                    "tracked": tracked_summary(gate_errors[g], steps),
                }
                for g in gates
            },
            "outline_by_px_per_m": points_table(by_points),
        }
    print(json.dumps(result, indent=1))
    if args.out:
        write_json(args.out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
