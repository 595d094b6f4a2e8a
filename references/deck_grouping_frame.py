"""What the deck grouping finds on one time step: per camera and class, each grouped set's support
and its hypothesis pose's distance (m) and heading error (°) to the nearest true aircraft.
References/README.md, "Grouping by the deck" (frame 10 of the built-in scenario with pt1).

    .venv/bin/python references/deck_grouping_frame.py runs/demo/render runs/weights_pt1/pifpaf.pt --frame 10
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import torch

from patriot.assets import aircraft_classes, load_aircraft
from patriot.data.rendered import RenderedDataset
from patriot.pipelines.deck_grouping import WING_MODELS, candidates_from_instances, group_on_deck
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import load_images


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("dataset", help="a rendered dataset (patriot render)")
    parser.add_argument("checkpoint", help="pifpaf or higherhrnet weights")
    parser.add_argument("--pipeline", choices=["pifpaf", "higherhrnet"], default="pifpaf")
    parser.add_argument("--frame", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(1)
    dataset = RenderedDataset(args.dataset)
    frame_set = next(f for f in dataset.frames() if f.frame == args.frame)
    truth = [a for a in dataset.truth[frame_set.frame].assets if a.class_name in aircraft_classes()]
    # the raw decoded sets in image px: the network's grouping with no selection
    pipeline = build_pipeline(
        args.pipeline,
        checkpoint=args.checkpoint,
        device="cpu",
        grouping="network",
        selection=None,
        outline=False,
    )
    decoded, _ = pipeline.keypoints(load_images(frame_set.image_paths))
    for camera_name in sorted({k.camera for k in decoded}):
        camera = dataset.camera_by_name[camera_name]
        for class_name in sorted({k.class_name for k in decoded if k.camera == camera_name}):
            sets = [k for k in decoded if k.camera == camera_name and k.class_name == class_name]
            candidates = candidates_from_instances(
                np.stack([k.xy for k in sets]), np.stack([k.confidence for k in sets])
            )
            aircraft = load_aircraft(class_name)
            grouped = group_on_deck(camera, candidates, {w: aircraft.points(w) for w in WING_MODELS})
            rows = []
            for group in grouped:
                x, y, yaw = group.pose
                nearest = min(truth, key=lambda a: math.hypot(a.x - x, a.y - y))
                heading = (math.degrees(yaw) - (nearest.yaw_deg or 0.0) + 180.0) % 360.0 - 180.0
                rows.append(
                    f"support {group.support:.1f}: {math.hypot(nearest.x - x, nearest.y - y):.1f} m, {heading:+.1f}°"
                )
            print(
                f"{camera_name} {class_name}: {len(candidates)} candidates; " + ("; ".join(rows) or "no set")
            )


if __name__ == "__main__":
    main()
