"""Frame by frame, one aircraft's heading error: the fused detection's and the tracker's.

Reads the per-step detections ``references/tracker_replay.py`` caches (``--cache``), replays the
runner's tracker on them and prints, for each frame where ``--asset`` is in the truth: its true
yaw, the nearest fused detection's yaw error [deg] with its σ [deg] (``O`` where the outline stage
refined it) and the reported track's yaw error. It shows, for instance, that encdec's yaw-bin
headings for AC102 are biased for many frames in a row (+15° for a stretch), not single-frame
outliers, which the tracker's bias test takes for a turn.

    .venv/bin/python references/yaw_trace.py runs/demo/render runs/replay/encdec-on.pkl --asset AC102
"""

from __future__ import annotations

import argparse
import math
import pickle
from pathlib import Path

from tracker_replay import BASELINE, replay

from patriot.data.rendered import RenderedDataset
from patriot.evaluation.experiment import aircraft_truth
from patriot.records import DeckPose, wrap_deg
from patriot.tracking.tracker import TrackerConfig

NEAR_M = 5.0  # a detection or track farther than this from the truth is "none"


def nearest(poses: list[DeckPose], truth: DeckPose) -> DeckPose | None:
    best = min(poses, key=lambda p: math.hypot(p.x - truth.x, p.y - truth.y), default=None)
    if best is None or math.hypot(best.x - truth.x, best.y - truth.y) > NEAR_M:
        return None
    return best


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("dataset", type=Path, help="the rendered scenario the cache was made on")
    parser.add_argument("cache", type=Path, help="tracker_replay.py's --cache file")
    parser.add_argument("--asset", default="AC102")
    args = parser.parse_args()
    fused = pickle.loads(args.cache.read_bytes())
    truth = aircraft_truth(RenderedDataset(args.dataset))
    tracked = replay(fused, TrackerConfig(**BASELINE))
    print("frame  true yaw | detection error (σ, O: outline) | track error   [deg]")
    for detections, true, tracks in zip(fused, truth, tracked, strict=True):
        target = next((a for a in true.assets if a.id == args.asset), None)
        if target is None:
            continue
        row = f"{true.frame:5d}  {target.yaw_deg:7.1f} |"
        detection = nearest(detections.assets, target)
        if detection is None or detection.yaw_deg is None:
            row += "     none                  |"
        else:
            sigma = (
                math.degrees(math.sqrt(detection.covariance[2][2]))
                if detection.covariance is not None
                else math.nan
            )
            refined = "O" if detection.extra.get("outline_px") is not None else " "
            row += f" {wrap_deg(detection.yaw_deg - target.yaw_deg):+8.2f} (σ {sigma:5.2f} {refined})      |"
        track = nearest(tracks.assets, target)
        row += (
            "   none"
            if track is None or track.yaw_deg is None
            else f" {wrap_deg(track.yaw_deg - target.yaw_deg):+8.2f}"
        )
        print(row)


if __name__ == "__main__":
    main()
