"""Replay a bottom-up pipeline from its cached decoded keypoints, to compare deck-grouping and
tracking settings without rerunning the network.

The network pass and decoding (≈ 10 s a time step at one thread for pifpaf on the 7 cameras) are
run once and their raw decoded sets (image px, every instance, no selection) pickled to
``--cache``; each configuration then regroups them on the deck, solves, fuses, refines on the
outline (``--outline on``; needs the images, ≈ 1 s a step) and tracks, and is scored like
``patriot eval`` (in spec per aircraft, medians, false aircraft a step, MOTA). The pipeline's
code is the same as ``patriot eval``'s (:class:`patriot.pipelines.bottomup.BottomUpPipeline`
with its ``decoded_sets`` read from the cache), so a configuration's numbers are the numbers a
full run with it would give.

    .venv/bin/python references/grouping_replay.py runs/demo/render runs/weights_pt2/pifpaf.pt \\
        --cache runs/replay/pifpaf-pt2.pkl --outline on

Prints one line per configuration (the default first).
"""

from __future__ import annotations

import argparse
import dataclasses
import pickle
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from patriot.data.rendered import RenderedDataset
from patriot.evaluation.coco_truth import observable_from_coco
from patriot.evaluation.experiment import aircraft_truth
from patriot.evaluation.pose_metrics import evaluate_poses
from patriot.io import write_jsonl
from patriot.pipelines.bottomup import BottomUpPipeline
from patriot.pipelines.deck_grouping import GroupingOptions
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import load_images, run_pipeline
from patriot.records import Keypoints
from patriot.tracking.metrics import tracking_metrics

# the variations compared against the default GroupingOptions (name → field overrides)
CONFIGURATIONS: dict[str, dict] = {
    "default": {},
    "each camera alone, no track seeds (session 14)": {"across_cameras": False, "seed_from_tracks": False},
    "across cameras, no track seeds": {"seed_from_tracks": False},
    "each camera alone, track seeds": {"across_cameras": False},
    "inlier 5 % of the aircraft's size": {"inlier_fraction": 0.05},
    "inlier 8 % of the aircraft's size": {"inlier_fraction": 0.08},
}


def build_cache(
    dataset: RenderedDataset, pipeline: BottomUpPipeline
) -> dict[int, dict[str, list[Keypoints]]]:
    """Each time step's raw decoded sets by camera (the network pass and decoding, once)."""
    cache = {}
    for frame_set in tqdm(dataset.frames(), desc="decode", unit="frame"):
        images = frame_set.images if frame_set.images is not None else load_images(frame_set.image_paths)
        cache[frame_set.frame], _ = pipeline.decoded_sets(images)
    return cache


class CachedDecoding(BottomUpPipeline):
    """The pipeline with its network pass and decoding replaced by the cache (by frame, in the
    dataset's order: the runner asks for the steps in order)."""

    def __init__(self, base: BottomUpPipeline, cache: dict[int, dict[str, list[Keypoints]]], options):
        self.__dict__.update(base.__dict__)
        self.grouping_options = options
        self._steps = iter(sorted(cache))
        self._cache = cache

    def decoded_sets(self, images):
        return self._cache[next(self._steps)], {"network": 0.0, "decoding": 0.0}


def score(dataset: RenderedDataset, run) -> str:
    truth = aircraft_truth(dataset)
    where = str(dataset.root / "annotations.json")
    observable = observable_from_coco(dataset.coco, min_visible=6, where=where)
    result = evaluate_poses(truth, run.tracked, observable=observable)
    tracking = tracking_metrics(truth, run.tracked, gate_m=1.0)
    cells = [
        f"{name} {row.in_spec_pct:.0f}% {row.distance_median_m:.3f} m {row.angle_median_deg:.2f}°"
        for name, row in result.assets.items()
    ]
    fp = float(np.mean(result.false_positives))
    by_class = ", ".join(f"{c} {n}" for c, n in sorted(result.false_positives_by_class.items()))
    return (
        f"{' | '.join(cells)} | FP {fp:.2f} ({by_class}) | MOTA {tracking['mota']:.2f}"
        f" | recall {tracking['recall']:.2f} | IDsw {tracking['id_switches']}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("dataset", help="a rendered dataset (patriot render)")
    parser.add_argument("checkpoint", help="pifpaf or higherhrnet weights")
    parser.add_argument("--pipeline", choices=["pifpaf", "higherhrnet"], default="pifpaf")
    parser.add_argument("--cache", type=Path, required=True, help="decoded sets pickle (made if missing)")
    parser.add_argument("--outline", choices=["on", "off"], default="on")
    parser.add_argument(
        "--poses-out", type=Path, help="write each configuration's tracked poses here (N.jsonl, SPEC poses)"
    )
    parser.add_argument("--only", help="comma-separated configuration numbers, from 0 (default: all)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    dataset = RenderedDataset(args.dataset)
    base = build_pipeline(
        args.pipeline, checkpoint=args.checkpoint, device="cpu", outline=args.outline == "on"
    )
    if args.cache.is_file():
        cache = pickle.loads(args.cache.read_bytes())
    else:
        cache = build_cache(dataset, base)
        args.cache.parent.mkdir(parents=True, exist_ok=True)
        partial = args.cache.with_suffix(".partial")
        partial.write_bytes(pickle.dumps(cache))
        partial.replace(args.cache)
    names = list(CONFIGURATIONS)
    for name in [names[int(i)] for i in args.only.split(",")] if args.only else names:
        options = dataclasses.replace(GroupingOptions(), **CONFIGURATIONS[name])
        run = run_pipeline(dataset, CachedDecoding(base, cache, options), progress=False)
        print(f"{name}: {score(dataset, run)}", flush=True)
        if args.poses_out:
            args.poses_out.mkdir(parents=True, exist_ok=True)
            write_jsonl(args.poses_out / f"{names.index(name)}.jsonl", [r.to_json() for r in run.tracked])


if __name__ == "__main__":
    main()
