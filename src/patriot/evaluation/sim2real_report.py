"""The sim2real experiment's report: ``DIR/report.md``, ``DIR/metrics.json`` and ``DIR/plots/``
(:mod:`patriot.evaluation.sim2real` makes the scores).

``metrics.json``::

    {"primary_network": "hrnet", "clip": "real_test",
     "regimes": {"synthetic": {"oks_ap", "in_spec_pct", "px_median", "networks": {...}}, "real": ...,
                 "synthetic+real": ..., "synthetic+real-mixed": ...},
     "training": {network: {regime: {"steps", "epochs", "lr", ...}}},
     "targets": [{"target", "met", "detail"}], "datasets": {...}, "options": {...}}

A regime's ``oks_ap`` and ``in_spec_pct`` are the primary network's (the first of ``--networks``)
on the "real" test clip, the pose with the outline refinement on the nominal mesh (what a deployed
system runs); ``networks`` holds every network's numbers on both clips. The figures are drawn on
matplotlib's Agg canvas and written atomically (:func:`patriot.evaluation.plots.save_figure`).
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from patriot.evaluation.plots import COLOURS, save_figure
from patriot.evaluation.sim2real import CLIPS, IN_SPEC, REGIMES, Sim2RealConfig
from patriot.io import atomic_open, write_json

TARGET_REGIMES = ("synthetic", "real", "synthetic+real")  # the three the targets compare
POSE_ROWS = {
    "keypoints": "keypoints only",
    "outline_nominal": "+ outline, nominal mesh",
    "outline_true": "+ outline, true mesh",
}


def _fmt(value: Any, digits: int = 2, suffix: str = "") -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}f}{suffix}"
    return f"{value}{suffix}"


def regime_summary(scores: dict[str, dict[str, dict[str, Any]]], network: str, regime: str) -> dict[str, Any]:
    """One network's numbers in one regime on both clips (metrics.json's per-network entry)."""
    out: dict[str, Any] = {}
    for clip in CLIPS:
        record = scores[clip][network][regime]
        keypoints = record["keypoints"]
        best = [o for o in keypoints.get("oks_best", []) if o > 0]  # the truth aircraft some set found
        out[clip] = {
            "oks_ap": keypoints["oks_ap"],
            "oks_ap50": keypoints["oks_ap50"],
            "oks_median": keypoints.get("oks_median"),
            "oks_median_found": round(float(np.median(best)), 4) if best else None,
            "aircraft_found": len(best),
            "aircraft_labelled": len(keypoints.get("oks_best", [])),
            "px_median": record["px"]["median_px"],
            "px_p95": record["px"]["p95_px"],
            "detections_per_image": keypoints["detections_per_image"],
            "truth_aircraft_per_image": keypoints["truth_aircraft_per_image"],
            "confidence_median": keypoints["confidence_median"],
            "poses": record["poses"],
        }
    return out


def targets(scores: dict[str, dict[str, dict[str, Any]]], networks: tuple[str, ...]) -> list[dict[str, Any]]:
    """The experiment's targets, each stated as met or not with the numbers behind it."""
    found = []
    for network in networks:
        regimes = [r for r in REGIMES if r in scores["real_test"][network]]
        real = {r: scores["real_test"][network][r] for r in regimes}
        synthetic = {r: scores["synthetic_test"][network][r] for r in regimes}
        ap = {r: real[r]["keypoints"]["oks_ap"] for r in regimes}
        spec = {r: real[r]["poses"]["outline_nominal"]["in_spec_pct"] or 0.0 for r in regimes}
        best_ap = ap["synthetic+real"] > max(ap["synthetic"], ap["real"])
        best_spec = spec["synthetic+real"] > max(spec["synthetic"], spec["real"])
        found.append(
            {
                "target": f"{network}: synthetic+real beats both others on the real clip in OKS AP and in-spec share",
                "met": bool(best_ap and best_spec),
                "detail": "OKS AP "
                + ", ".join(f"{r} {ap[r]:.3f}" for r in TARGET_REGIMES)
                + "; in spec "
                + ", ".join(f"{r} {spec[r]:.1f} %" for r in TARGET_REGIMES),
            }
        )
        for regime, limit in (("synthetic", 10.0), ("synthetic+real", 3.0)):
            on_synthetic = synthetic[regime]["poses"]["outline_nominal"]["in_spec_pct"] or 0.0
            loss = on_synthetic - spec[regime]
            found.append(
                {
                    "target": f"{network} ({regime}): loses ≤ {limit:g} points of in-spec share from the "
                    "synthetic clip to the real one",
                    "met": bool(loss <= limit),
                    "detail": f"{on_synthetic:.1f} % → {spec[regime]:.1f} % ({loss:+.1f} points lost)",
                }
            )
        rows = []
        met = True
        for regime in regimes:
            outcome = real[regime].get("outline", {}).get("outline_nominal")
            poses = real[regime]["poses"]
            plain, nominal = poses["keypoints"], poses["outline_nominal"]
            better = (nominal["in_spec_pct"] or 0.0) >= (plain["in_spec_pct"] or 0.0) and (
                nominal["angle_median_deg"] is not None
                and plain["angle_median_deg"] is not None
                and nominal["angle_median_deg"] <= plain["angle_median_deg"]
            )
            met &= better
            rows.append(
                f"{regime}: {_fmt(plain['in_spec_pct'], 1)} → {_fmt(nominal['in_spec_pct'], 1)} % in spec, "
                f"median yaw {_fmt(plain['angle_median_deg'], 2)}° → {_fmt(nominal['angle_median_deg'], 2)}°"
                + (
                    f" (refined {outcome['refined']}, {outcome.get('scaled', 0)} of them with the scales fitted, "
                    f"refused by the shape check {outcome['mismatch']}, "
                    f"no trusted fit {outcome['no_fit']})"
                    if outcome
                    else ""
                )
            )
        found.append(
            {
                "target": f"{network}: on the real clip the outline on the nominal mesh improves on the "
                "keypoint-only poses (in-spec share and median heading error, every regime)",
                "met": bool(met),
                "detail": "; ".join(rows),
            }
        )
    return found


def plot_detections(path: Path, scores: dict[str, dict[str, dict[str, Any]]], network: str) -> None:
    """Detections per image and their confidence per regime on the real clip (the prototype's
    Figure 18): left, how many aircraft keypoint sets each image got against the truth aircraft
    in it; right, the distribution of the sets' confidences."""
    figure = Figure(figsize=(10, 3.8))
    left, right = figure.subplots(1, 2)
    truths = None
    for i, regime in enumerate(REGIMES):
        keypoints = scores["real_test"][network][regime]["keypoints"]
        counts = np.asarray(keypoints["detections"], dtype=float)
        truths = np.asarray(keypoints["truth_aircraft"], dtype=float)
        left.plot(np.arange(len(counts)), counts, "o-", ms=3, color=COLOURS[i], label=regime)
        confidences = np.asarray(keypoints["confidences"], dtype=float)
        if confidences.size:
            right.hist(
                confidences,
                bins=np.linspace(0, 1, 21),
                histtype="step",
                lw=1.8,
                color=COLOURS[i],
                label=regime,
            )
    if truths is not None:
        left.plot(np.arange(len(truths)), truths, "k--", lw=1, label="truth (≥ 6 visible keypoints)")
    left.set_xlabel("image of the real test clip")
    left.set_ylabel("aircraft detections")
    left.set_title(f"{network}: detections per image")
    left.legend(fontsize=7)
    right.set_xlabel("detection confidence (mean keypoint confidence)")
    right.set_ylabel("detections")
    right.set_title(f"{network}: confidence of the detections")
    right.legend(fontsize=7)
    figure.tight_layout()
    save_figure(figure, path)


def plot_in_spec(path: Path, scores: dict[str, dict[str, dict[str, Any]]], network: str) -> None:
    """In-spec share per regime and pose row, on both clips."""
    figure = Figure(figsize=(11, 3.6))
    axes = figure.subplots(1, 2, sharey=True)
    for ax, clip in zip(axes, CLIPS, strict=True):
        rows = [r for r in POSE_ROWS if r in scores[clip][network]["synthetic"]["poses"]]
        width = 0.8 / len(rows)
        for j, row in enumerate(rows):
            values = [scores[clip][network][r]["poses"][row]["in_spec_pct"] or 0.0 for r in REGIMES]
            ax.bar(np.arange(len(REGIMES)) + j * width, values, width, color=COLOURS[j], label=POSE_ROWS[row])
        ax.set_xticks(np.arange(len(REGIMES)) + width * (len(rows) - 1) / 2, REGIMES, fontsize=7)
        ax.set_title(f"{network} on the {clip.replace('_', ' ')} clip")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("% of aircraft-frames in spec (1 m, 0.5°)")
    figure.tight_layout()
    save_figure(figure, path)


def write_sim2real_report(
    root: Path, config: Sim2RealConfig, scores: dict[str, dict[str, dict[str, Any]]], datasets: dict[str, Any]
) -> dict[str, Any]:
    """Write report.md, metrics.json and plots/ into ``root``; returns metrics.json's content."""
    networks = tuple(config.networks)
    primary = networks[0]
    regimes = {}
    for regime in REGIMES:
        per_network = {n: regime_summary(scores, n, regime) for n in networks}
        headline = per_network[primary]["real_test"]
        regimes[regime] = {
            "oks_ap": headline["oks_ap"],
            "in_spec_pct": headline["poses"]["outline_nominal"]["in_spec_pct"],
            "px_median": headline["px_median"],
            "networks": per_network,
        }
    found = targets(scores, networks)
    datasets = dict(datasets)
    training = datasets.pop("training", {})
    options = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(config).items()}
    options.pop("progress")
    options.pop("force")
    metrics = {
        "primary_network": primary,
        "clip": "real_test",
        "pose_row": "outline_nominal",
        "regimes": regimes,
        "training": training,
        "targets": found,
        "datasets": datasets,
        "options": options,
        "command": command_line(config),
    }
    plots = root / "plots"
    plots.mkdir(parents=True, exist_ok=True)
    for network in networks:
        plot_detections(plots / f"detections_{network}.png", scores, network)
        plot_in_spec(plots / f"in_spec_{network}.png", scores, network)
    write_json(root / "metrics.json", metrics)
    with atomic_open(root / "report.md") as handle:
        handle.write(report_markdown(metrics, scores, networks))
    return metrics


def command_line(config: Sim2RealConfig) -> str:
    """The command that makes this report (every option that differs from its default)."""
    defaults = Sim2RealConfig(out=config.out)
    flags = {
        "scale": "--scale",
        "real_scenes": "--real-scenes",
        "cameras_per_scene": "--cameras-per-scene",
        "real_val_fraction": "--real-val-fraction",
        "real_data": "--real-data",
        "test_frames": "--test-frames",
        "test_cameras": "--test-cameras",
        "networks": "--networks",
        "epochs": "--epochs",
        "scratch_epochs": "--scratch-epochs",
        "mix_scenes": "--mix-scenes",
        "scratch_lr": "--scratch-lr",
        "finetune_lr": "--finetune-lr",
        "warmup_steps": "--warmup-steps",
        "seed": "--seed",
        "threads": "--threads",
        "renderer": "--renderer",
    }
    parts = ["patriot", "experiment", "sim2real", "--out", str(config.out)]
    for name, flag in flags.items():
        value = getattr(config, name)
        if value == getattr(defaults, name) or value is None:
            continue
        parts += [flag, *(map(str, value) if isinstance(value, tuple) else [str(value)])]
    return " ".join(parts)


def report_markdown(metrics: dict[str, Any], scores: dict[str, Any], networks: tuple[str, ...]) -> str:
    data = metrics["datasets"]
    lines = [
        '# Synthetic vs "real": the keypoint networks trained four ways',
        "",
        f"Command: `{metrics['command']}`",
        "",
        'The "real" domain stands in for carrier footage: Blender Cycles images (path-traced light, '
        "weathered paint, puddles on the deck, mirror-like canopies) of aircraft whose airframes differ "
        "from the model PATRIOT fits (part scales 2–4 % off, stores, antennas, chocks; recorded in the "
        "truth), through a noisier, blurred, under-exposed, JPEG-compressed camera. The synthetic domain "
        "is the OpenGL renderer with nominal airframes, the one data D (the shipped weights' training "
        "set) was rendered with.",
        "",
        f"- real training set: {data['real_train'].get('images', '?')} images "
        f"({data['real_train'].get('annotations', '?')} annotations)"
        + (
            f", validation {data['real_val'].get('images', '?')} images"
            if data.get("real_val")
            else ", no validation split"
        ),
        f"- synthetic mix: {data.get('synthetic_mix', {}).get('images', '?')} images "
        f"({data.get('synthetic_mix', {}).get('annotations', '?')} annotations) of other random scenes "
        "through the OpenGL renderer, nominal airframes (data D's generator)",
        f"- real test clip: {data['real_test'].get('images', '?')} images of the scripted clip "
        "`synth/scenarios/sim2real/clip.json` (three aircraft, one taxiing past the others, crew, a "
        "tractor), Cycles, perturbed airframes",
        f"- synthetic test clip: the same {data['synthetic_test'].get('images', '?')} images through the "
        "OpenGL renderer, nominal airframes",
        "",
        "Regimes: **synthetic** — the shipped weights (`src/patriot/weights/`), trained on synthetic data "
        "D only; **real** — from scratch on the real training set; **synthetic+real** — the shipped "
        "weights fine-tuned on the real training set (`patriot train --init`); **synthetic+real-mixed** "
        "— the shipped weights fine-tuned on the real training set and the synthetic mix together "
        "(`patriot train --data REAL MIX`: every batch drawn from both). The hrnet pipeline finds "
        "its aircraft with the shipped detector in every regime; pifpaf is the ShuffleNetV2 one "
        "(`pifpaf_shufflenet.pt`). Keypoint OKS AP: pycocotools with the keypoint file's sigmas, each "
        "keypoint set of the pipeline's keypoint-only run scored by its mean keypoint confidence; pixel "
        "errors: visible keypoints of matched instances; median OKS: of each truth aircraft (≥ 6 visible "
        "keypoints) with its best keypoint set, 0 where it has none, and over the found ones (OKS > 0; "
        "found / labelled) (pycocotools' OKS matrix; the AP thresholds start at 0.5, and a keypoint a "
        "set lacks counts as missed, as COCO scores it). "
        f"In spec: {IN_SPEC}, over every aircraft-frame of the clip.",
        "",
        "## Training",
        "",
        "Each regime's training, from its log (the synthetic regime's: the shipped weights' runs on data D, "
        "summed): optimizer steps and epochs, batch size and peak learning rate of its last run, the first "
        "and last logged training loss, and its last validation (the real validation split; the shipped "
        "weights': data C) OKS AP and median keypoint error.",
        "",
        "| network | regime | steps | epochs | batch | peak lr | loss first → last | val OKS AP | val median px |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for network in networks:
        for regime in REGIMES:
            run = metrics.get("training", {}).get(network, {}).get(regime)
            if not run:
                lines.append(f"| {network} | {regime} | – | – | – | – | – | – | – |")
                continue
            lines.append(
                f"| {network} | {regime} | {run['steps']} | {run['epochs']} | {_fmt(run['batch_size'])} | "
                f"{'–' if run['lr'] is None else format(run['lr'], 'g')} | {_fmt(run['loss_first'], 3)} → {_fmt(run['loss_last'], 3)} | "
                f"{_fmt(run['val_oks_ap'], 3)} | {_fmt(run['val_px_median'], 1)} |"
            )
    lines += [
        "",
        "## Keypoints",
        "",
        "| network | regime | clip | OKS AP | AP50 | median OKS | median OKS, found (found / labelled) | median px | p95 px | detections / image | truth / image | median confidence |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for network in networks:
        for regime in REGIMES:
            for clip in CLIPS:
                row = metrics["regimes"][regime]["networks"][network][clip]
                lines.append(
                    f"| {network} | {regime} | {clip.replace('_test', '')} | {_fmt(row['oks_ap'], 3)} | "
                    f"{_fmt(row['oks_ap50'], 3)} | {_fmt(row.get('oks_median'), 2)} | "
                    f"{_fmt(row.get('oks_median_found'), 2)} ({row.get('aircraft_found')} / "
                    f"{row.get('aircraft_labelled')}) | "
                    f"{_fmt(row['px_median'], 1)} | {_fmt(row['px_p95'], 1)} | "
                    f"{_fmt(row['detections_per_image'], 2)} | {_fmt(row['truth_aircraft_per_image'], 2)} | "
                    f"{_fmt(row['confidence_median'], 2)} |"
                )
    lines += [
        "",
        "## Poses",
        "",
        "| network | regime | clip | pose | aircraft-frames (matched) | in spec % | median m | p95 m | median ° | p95 ° |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for network in networks:
        for regime in REGIMES:
            for clip in CLIPS:
                for row_name, poses in metrics["regimes"][regime]["networks"][network][clip]["poses"].items():
                    lines.append(
                        f"| {network} | {regime} | {clip.replace('_test', '')} | {POSE_ROWS[row_name]} | "
                        f"{poses.get('frames')} ({poses.get('matched_frames')}) | {_fmt(poses['in_spec_pct'], 1)} | {_fmt(poses['distance_median_m'], 2)} | "
                        f"{_fmt(poses['distance_p95_m'], 2)} | {_fmt(poses['angle_median_deg'], 2)} | "
                        f"{_fmt(poses['angle_p95_deg'], 2)} |"
                    )
    lines += [
        "",
        "On the synthetic clip every aircraft is its nominal mesh, so the true-mesh row is the nominal one.",
        "",
        "## What the outline refinement did",
        "",
        "Fused aircraft poses of each run: refined by a trusted fit (and of them, with the model's "
        "length and span scales fitted); refused by the shape check (a supported fit whose median "
        "point-to-edge residual exceeds `max_median_residual_px`, the keypoint pose standing); no fit "
        "with enough support; left by the step's budget.",
        "",
        "| network | regime | clip | mesh | refined | scales fitted | refused (shape) | no trusted fit | budget |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for network in networks:
        for regime in REGIMES:
            for clip in CLIPS:
                for row_name, n in scores[clip][network][regime].get("outline", {}).items():
                    lines.append(
                        f"| {network} | {regime} | {clip.replace('_test', '')} | {row_name.split('_')[1]} | "
                        f"{n['refined']} | {n.get('scaled', 0)} | {n['mismatch']} | {n['no_fit']} | "
                        f"{n['unrefined']} |"
                    )
    lines += [
        "",
        "The outline refinement keeps a fit only where it is trusted: enough of the outline on image "
        "edges (support), near its start and the tracker's prediction, and a median point-to-edge "
        "residual under `max_median_residual_px` — a model of the wrong shape leaves part of its outline "
        "a pixel or more off the edges and is refused, the keypoint pose standing. A trusted fit is "
        "fitted once more with the model's length and span scales as nuisance parameters (a Gaussian "
        "prior N(1, `scale_prior_sigma`²) on each); that fit is kept where the larger departure of its "
        "scales from 1 lies between `min_scale_departure` and `max_scale_departure` (an airframe a few "
        "percent off its type's model; under it the model's scales stand, above it the model is wrong), "
        "and the pose's covariance is then its marginal over the scales. A kept fit is combined with "
        "the keypoint pose by their information (`src/patriot/pipelines/outline_config.py`).",
        "",
        "## Targets",
        "",
        "| target | met | numbers |",
        "| --- | --- | --- |",
    ]
    for target in metrics["targets"]:
        lines.append(f"| {target['target']} | {'yes' if target['met'] else 'no'} | {target['detail']} |")
    lines += ["", "## Figures", ""]
    for network in networks:
        lines += [
            f"![detections and confidence, {network}](plots/detections_{network}.png)",
            "",
            f"![in-spec share, {network}](plots/in_spec_{network}.png)",
            "",
        ]
    return "\n".join(lines) + "\n"
