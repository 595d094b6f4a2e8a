"""The scoring of the synthetic-vs-real experiment (:mod:`patriot.evaluation.sim2real`): one trained
network's pipeline on one clip (:func:`score_network`: keypoint OKS AP and pixel errors, the pose
rows with and without the outline refinement), what the outline refinement did to each pose
(:func:`outline_outcomes`), and how big the training behind a checkpoint was
(:func:`training_summary`, from its log)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

POSE_FIELDS = (
    "in_spec_pct",
    "in_spec_observable_pct",
    "matched_frames",
    "frames",
    "distance_median_m",
    "distance_p95_m",
    "angle_median_deg",
    "angle_p95_deg",
)


def score_network(
    clip_dir: Path, pipeline: str, checkpoint: Path, meshes: tuple[str, ...], seed: int = 0
) -> dict[str, Any]:
    """One network's pipeline on one clip: keypoint metrics of its keypoint-only run (OKS AP,
    pixel errors, detections per image and their confidence) and the pose rows ``keypoints``,
    ``outline_nominal`` and (in ``meshes``) ``outline_true``."""
    from patriot.choices import DEFAULT_SOLVER
    from patriot.evaluation.experiment import Variant, score_dataset

    variants = {"keypoints": Variant(pipeline, DEFAULT_SOLVER, outline=False, checkpoint=checkpoint)}
    for mesh in meshes:
        variants[f"outline_{mesh}"] = Variant(
            pipeline, DEFAULT_SOLVER, outline=True, checkpoint=checkpoint, outline_mesh=mesh
        )
    scores = score_dataset(clip_dir, list(variants.values()), seed=seed, progress=False)
    keypoint_label = variants["keypoints"].label
    run = scores.runs[keypoint_label]
    record: dict[str, Any] = {
        "pipeline": pipeline,
        "checkpoint": str(checkpoint),
        "keypoints": keypoint_scores(clip_dir, run.keypoints),
        "px": scores.keypoint_errors[keypoint_label]["all"],
        "poses": {},
    }
    record["outline"] = {}
    for name, variant in variants.items():
        overall = scores.results[variant.label].overall.to_json()
        record["poses"][name] = {k: overall.get(k) for k in POSE_FIELDS}
        if name != "keypoints":
            record["outline"][name] = outline_outcomes(scores.runs[variant.label].fused)
    return record


def outline_outcomes(fused: list) -> dict[str, int]:
    """What the outline refinement did to each fused aircraft pose of a run: ``refined`` (a
    trusted fit moved it; ``scaled`` of them with the model's length and span scales fitted, the
    airframe found off its model), ``mismatch`` (a supported fit refused by the shape check: its median
    point-to-edge residual over ``max_median_residual_px``, so the keypoint pose stands),
    ``unrefined`` (the step's budget ran out first) and ``no_fit`` (no fit with enough support
    near the start and the prediction)."""
    from patriot.assets import aircraft_classes

    aircraft = set(aircraft_classes())
    counts = {"refined": 0, "scaled": 0, "mismatch": 0, "unrefined": 0, "no_fit": 0}
    for record in fused:
        for pose in record.assets:
            if pose.class_name not in aircraft:
                continue
            if pose.outline == "mismatch":
                counts["mismatch"] += 1
            elif pose.outline_px is not None:
                counts["refined"] += 1
                counts["scaled"] += pose.outline_scales is not None
            elif pose.outline == "unrefined":
                counts["unrefined"] += 1
            else:
                counts["no_fit"] += 1
    return counts


def keypoint_scores(clip_dir: Path, keypoints: dict[int, list]) -> dict[str, Any]:
    """OKS AP (pycocotools, the aircraft keypoint file's sigmas) of a run's aircraft keypoint sets
    against the clip's COCO labels, each set scored by the mean confidence of its found keypoints
    (a keypoint the set lacks is at (0, 0), as COCO scores it: a miss); each truth aircraft's OKS
    with its best set (``oks_best``, its median ``oks_median``; :func:`best_oks`); and per image
    the number of sets and the truth aircraft (≥ 6 visible keypoints), with every set's score (the
    detections-and-confidence figure)."""
    from patriot.assets import aircraft_classes, load_aircraft
    from patriot.data.coco_dataset import load_coco
    from patriot.evaluation.coco_scores import best_oks, keypoint_ap

    data = load_coco(clip_dir)
    aircraft = set(aircraft_classes())
    image_of = {(int(info["frame"]), info["camera"]): image_id for image_id, info in data.images.items()}
    category_of = {c["name"]: k for k, c in data.categories.items()}
    results: list[dict[str, Any]] = []
    per_image: dict[int, list[float]] = {image_id: [] for image_id in data.images}
    for frame, sets in keypoints.items():
        for kp in sets:
            image_id = image_of.get((int(frame), kp.camera))
            if image_id is None or kp.class_name not in aircraft:
                continue
            found = kp.confidence > 0
            score = float(kp.confidence[found].mean()) if found.any() else 0.0
            xy = np.where(np.isfinite(kp.xy), kp.xy, 0.0)
            flat = np.column_stack([xy, kp.confidence]).reshape(-1)
            results.append(
                {
                    "image_id": image_id,
                    "category_id": category_of[kp.class_name],
                    "keypoints": flat.tolist(),
                    "score": score,
                }
            )
            per_image[image_id].append(round(score, 4))
    truth_per_image = {
        image_id: sum(
            1
            for ann in anns
            if data.categories[ann["category_id"]]["name"] in aircraft
            and sum(1 for v in (ann.get("keypoints") or [])[2::3] if v == 2) >= 6
        )
        for image_id, anns in data.annotations.items()
    }
    sigmas = load_aircraft("fa18").sigmas
    ap = keypoint_ap(data, sorted(data.images), results, sigmas)
    aircraft_ids = [k for k, c in data.categories.items() if c["name"] in aircraft]
    oks = best_oks(data, sorted(data.images), results, sigmas, min_visible=6, category_ids=aircraft_ids)
    counts = [len(per_image[i]) for i in sorted(per_image)]
    truths = [truth_per_image.get(i, 0) for i in sorted(per_image)]
    scores = [s for i in sorted(per_image) for s in per_image[i]]
    return {
        "oks_ap": ap["oks_AP"],
        "oks_ap50": ap["oks_AP50"],
        "oks_median": round(float(np.median(oks)), 4) if oks else None,
        "oks_best": oks,
        "images": len(counts),
        "detections_per_image": round(float(np.mean(counts)), 3) if counts else None,
        "truth_aircraft_per_image": round(float(np.mean(truths)), 3) if truths else None,
        "detections": counts,
        "truth_aircraft": truths,
        "confidences": scores,
        "confidence_median": round(float(np.median(scores)), 4) if scores else None,
    }


def training_summary(checkpoint: Path) -> dict[str, Any] | None:
    """How big the training behind ``checkpoint`` was, from its log (``CKPT.log.jsonl``; the
    shipped weights' ``weights/<name>.log.jsonl``, every run that made them in turn): finished
    runs, their optimizer steps and epochs summed, the last run's batch size and peak lr, the
    first and last logged training loss, the file its last run started from (``init``), and the
    last validation's OKS AP and median pixel error. None when there is no log."""
    from patriot.io import read_jsonl
    from patriot.models.checkpoint import training_log_path

    checkpoint = Path(checkpoint)
    path = training_log_path(checkpoint)
    if not path.is_file():
        path = checkpoint.with_suffix(".log.jsonl")  # a shipped file's log
    if not path.is_file():
        return None
    events = list(read_jsonl(path))
    starts = [e for e in events if e.get("event") == "start"]
    done = [e for e in events if e.get("event") == "done"]
    losses = [e["loss"] for e in events if "loss" in e and "event" not in e]
    config = starts[-1]["config"] if starts else {}
    # a resumed run logs "start" again: its epochs count once, from the start before its "done"
    epochs, last_start = 0, None
    for event in events:
        if event.get("event") == "start":
            last_start = event
        elif event.get("event") == "done" and last_start is not None:
            epochs += int(last_start["config"]["epochs"])
    metrics = done[-1].get("metrics", {}) if done else {}
    return {
        "log": path.name,
        "runs": len(done),
        "steps": sum(int(e["step"]) for e in done),
        "epochs": epochs,
        "batch_size": config.get("batch_size"),
        "lr": config.get("lr"),
        "init": Path(config["init"]).name
        if config.get("init")
        else None,  # the file, not this machine's path
        "loss_first": round(float(losses[0]), 4) if losses else None,
        "loss_last": round(float(losses[-1]), 4) if losses else None,
        "val_oks_ap": metrics.get("oks_AP"),
        "val_px_median": metrics.get("px_median"),
    }
