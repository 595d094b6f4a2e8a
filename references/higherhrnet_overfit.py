"""Does HigherHRNet (as `patriot train higherhrnet` builds it) leave the all-zero heatmap plateau?
Fit a handful of training frames from scratch with one heatmap loss and print, every 10 steps,
the loss and the mean predicted heatmap at the keypoints (target > 0.5; 1 would be a perfect fit,
0 the plateau). The first CPU run of the recipe (plain MSE, 277 steps of 4 frames) ended with
0.00 there (references/README.md, "Bottom-up").

    .venv/bin/python references/higherhrnet_overfit.py --data runs/dataC/train --heatmap-loss mse
    .venv/bin/python references/higherhrnet_overfit.py --data runs/dataC/train --heatmap-loss balanced
"""

from __future__ import annotations

import argparse

import torch

from patriot.commands.train import frame_size
from patriot.data.coco_dataset import load_coco
from patriot.models.higherhrnet import HEATMAP_LOSSES, HigherHRNet, HigherHRNetConfig, higherhrnet_loss
from patriot.training.tasks import aircraft_category_names, stack
from patriot.training.tasks_bottomup import FullFrameDataset, HigherHRNetTask


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", default="runs/dataC/train")
    parser.add_argument("--frames", type=int, default=4, help="frames fitted (every 10th)")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--input-size", type=int, default=320, help="frame width fed to the network")
    parser.add_argument("--heatmap-loss", choices=sorted(HEATMAP_LOSSES), default="mse")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    data = load_coco(args.data)
    config = HigherHRNetConfig(
        classes=tuple(aircraft_category_names(data)),
        input_size=frame_size(args.input_size),
        heatmap_loss=args.heatmap_loss,
    )
    task = HigherHRNetTask(data, None, config=config)
    dataset = FullFrameDataset(data, config.classes, config.input_size, task.encode)
    batch = stack([dataset[(0, i)] for i in range(0, 10 * args.frames, 10)])
    keys = ("heatmaps_low", "heatmaps_high", "tag_index", "tag_valid")
    model = HigherHRNet(config)
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-3)
    for step in range(args.steps):
        outputs = model(batch["image"])
        loss, parts = higherhrnet_loss(
            outputs, {k: batch[k] for k in keys}, config.tag_weight, config.heatmap_loss, config.tag_push
        )
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if step % 10 == 0 or step == args.steps - 1:
            at_keypoints = outputs["heatmaps_high"][batch["heatmaps_high"] > 0.5].mean().item()
            print(
                f"step {step}: loss {loss.item():.5f} (high {parts['heatmap_high']:.5f}), "
                f"predicted heatmap at the keypoints {at_keypoints:.3f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
