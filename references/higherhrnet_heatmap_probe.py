"""Has a trained HigherHRNet left the all-zero heatmap plateau? For a few validation frames, print
its predicted heatmaps' mean at the keypoints (target > 0.5; 1 is a perfect fit, 0 the plateau)
and their maximum anywhere, at both resolutions (references/README.md, "HigherHRNet's first CPU run").

    .venv/bin/python references/higherhrnet_heatmap_probe.py runs/weights_hh/higherhrnet.pt runs/dataC/val
"""

from __future__ import annotations

import argparse

import torch

from patriot.data.coco_dataset import load_coco
from patriot.models.checkpoint import load_model
from patriot.training.tasks_bottomup import FullFrameDataset, HigherHRNetTask


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("checkpoint")
    parser.add_argument("data")
    parser.add_argument("--frames", type=int, default=6, help="frames probed (every 5th)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    model, saved = load_model(args.checkpoint, "higherhrnet", torch.device("cpu"))
    config = saved.model_config()
    data = load_coco(args.data)
    dataset = FullFrameDataset(
        data, config.classes, config.input_size, HigherHRNetTask(data, config=config).encode
    )
    for index in range(0, 5 * args.frames, 5):
        item = dataset[(0, index)]
        with torch.no_grad():
            outputs = model(item["image"][None])
        for key in ("heatmaps_low", "heatmaps_high"):
            predicted, target = outputs[key][0].float(), torch.as_tensor(item[key])
            at = predicted[target > 0.5]
            value = f"{at.mean().item():.3f}" if len(at) else "—"
            print(f"frame {index} {key}: at the keypoints {value}, max {predicted.max().item():.3f}")


if __name__ == "__main__":
    main()
