"""Replay the deck tracker on a pipeline's cached per-step detections, to compare tracker settings.

A pipeline's detections (its fused per-time-step poses, before the tracker) are computed once and
cached; each tracker configuration is then replayed on them in a second and scored like
``patriot eval`` does (in spec per aircraft, false positives, MOTA, identity switches). The top-down
pipelines crop where the tracker expects an aircraft (track hints), so a replay with other settings
is close to, not the same as, a full ``patriot eval`` run: confirm a winner with one.

    .venv/bin/python references/tracker_replay.py runs/demo/render encdec --outline off \\
        --cache runs/replay/encdec-off.pkl

Prints one line per configuration (the default first).
"""

from __future__ import annotations

import argparse
import pickle
from pathlib import Path

from patriot.data.rendered import RenderedDataset
from patriot.evaluation.coco_truth import observable_from_coco
from patriot.evaluation.experiment import Variant, aircraft_truth, run_variant
from patriot.evaluation.pose_metrics import evaluate_poses
from patriot.records import PosesRecord
from patriot.tracking.filters import FilterConfig
from patriot.tracking.metrics import tracking_metrics
from patriot.tracking.tracker import DeckTracker, TrackerConfig

# the runner's tracker (pipelines/runner.py) and the variations compared against it
BASELINE = {"confirm_at_start": True, "high_confidence": 0.3}
CONFIGS: dict[str, dict] = {
    "default": {},
    "gate on the track alone": {"gate_on_innovation": False},
    "any yaw jump a turn": {"filter": FilterConfig(max_yaw_rate_dps=1e9)},
}


def cached_detections(dataset_dir: Path, variant: Variant, cache: Path) -> list[PosesRecord]:
    if cache.exists():
        return pickle.loads(cache.read_bytes())
    run = run_variant(RenderedDataset(dataset_dir), variant)
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_bytes(pickle.dumps(run.fused))
    return run.fused


def replay(fused: list[PosesRecord], config: TrackerConfig) -> list[PosesRecord]:
    tracker = DeckTracker(config)
    return [PosesRecord(r.frame, r.t, None, tracker.update(r.t, r.assets)) for r in fused]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("dataset", type=Path)
    parser.add_argument("pipeline")
    parser.add_argument("--outline", choices=("on", "off"), default="off")
    parser.add_argument("--solver", default="deck")
    parser.add_argument("--cache", type=Path, required=True)
    args = parser.parse_args()
    variant = Variant(args.pipeline, args.solver, outline=args.outline == "on")
    fused = cached_detections(args.dataset, variant, args.cache)
    dataset = RenderedDataset(args.dataset)
    truth = aircraft_truth(dataset)
    observable = observable_from_coco(dataset.coco, min_visible=6, where=str(args.dataset))
    for name, changes in CONFIGS.items():
        tracked = replay(fused, TrackerConfig(**BASELINE, **changes))
        scored = evaluate_poses(truth, tracked, observable=observable)
        tracking = tracking_metrics(truth, tracked, gate_m=1.0)
        rows = " ".join(
            f"{a.asset_id} {a.in_spec_pct:.0f}% {a.distance_median_m or float('nan'):.2f}m "
            f"{a.angle_median_deg or float('nan'):.1f}°"
            for a in scored.assets.values()
        )
        print(
            f"{name:24s} {rows} | FP {scored.overall.false_positives_per_frame:.2f}/frame "
            f"MOTA {tracking['mota']:.2f} IDsw {tracking['id_switches']} frag {tracking['fragmentations']}"
        )


if __name__ == "__main__":
    main()
