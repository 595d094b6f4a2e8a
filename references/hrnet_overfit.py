"""Can HRNet (as `patriot train hrnet` builds it) and its loss learn at all? Fit a handful of
training crops from scratch and print the heatmap MSE and the soft-argmax error (cells) every
10 steps. Used to tell a plateau of the full run from a bug (references/README.md).

    .venv/bin/python references/hrnet_overfit.py --data runs/data/train --crops 16 --steps 60
"""

from __future__ import annotations

import argparse

import torch

from patriot.data.coco_dataset import KeypointCropDataset, load_coco
from patriot.data.codecs import HeatmapCodec
from patriot.models.hrnet import HRNetConfig, HRNetKeypoints, coordinate_loss, heatmap_loss
from patriot.training.tasks import COORDINATE_LOSS_WEIGHT, stack


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", default="runs/data/train")
    parser.add_argument("--crops", type=int, default=16, help="crops fitted (every 10th annotation)")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--input-size", type=int, default=128)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    config = HRNetConfig(num_keypoints=17, input_size=(args.input_size, args.input_size))
    dataset = KeypointCropDataset(
        load_coco(args.data), HeatmapCodec(config.input_size, config.stride, config.sigma)
    )
    batch = stack([dataset[(0, i)] for i in range(0, 10 * args.crops, 10)])
    model = HRNetKeypoints(config)
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-3)
    for step in range(args.steps):
        predicted = model(batch["image"])
        heatmap = heatmap_loss(predicted, batch["heatmaps"], batch["weights"])
        cells = coordinate_loss(predicted, batch["cells"], batch["weights"])
        optimizer.zero_grad()
        (heatmap + COORDINATE_LOSS_WEIGHT * cells).backward()
        optimizer.step()
        if step % 10 == 0 or step == args.steps - 1:
            print(
                f"step {step}: heatmap MSE {heatmap.item():.5f}, soft-argmax error {cells.item():.3f} cells",
                flush=True,
            )


if __name__ == "__main__":
    main()
