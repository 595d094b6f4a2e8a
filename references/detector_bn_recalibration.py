"""Does recomputing the detector's BatchNorm statistics help? (Training at batch 2 gives noisy
running statistics.) Validates a detector checkpoint (pycocotools box AP on --val), resets every
BatchNorm's running mean/variance, re-estimates them as a plain average over --images training
images (backbone passes in train mode, no gradients) and validates again.

    .venv/bin/python references/detector_bn_recalibration.py --checkpoint runs/train/detector-stage1.pt
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from patriot.data.coco_dataset import DetectionDataset, load_coco
from patriot.models.checkpoint import load_model
from patriot.training.tasks import DetectorTask


def box_ap(task: DetectorTask, model: torch.nn.Module, limit: int) -> dict[str, float]:
    metrics = task.validate(model, torch.device("cpu"), limit, False)
    return {k: round(v, 4) for k, v in metrics.items() if k.startswith("bbox_AP")}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--data", default="runs/data/train")
    parser.add_argument("--val", default="runs/data/val")
    parser.add_argument("--images", type=int, default=200)
    parser.add_argument("--val-limit", type=int, default=80)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    train, val = load_coco(args.data), load_coco(args.val)
    model, checkpoint = load_model(args.checkpoint, "detector")
    model.float()
    config = checkpoint.model_config()
    task = DetectorTask(train, val, config=config)
    print("as trained:", box_ap(task, model, args.val_limit), flush=True)
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.reset_running_stats()
            module.momentum = None  # cumulative average
    images = DetectionDataset(
        train, list(config.class_names), min_size=config.min_size, max_size=config.max_size
    )
    model.train()
    with torch.no_grad():
        for index in np.linspace(0, len(images) - 1, args.images).astype(int):
            image, _ = images[(0, int(index))]
            model.backbone(model.transform([image])[0].tensors)
    print(f"BatchNorm re-estimated on {args.images} images:", box_ap(task, model, args.val_limit))


if __name__ == "__main__":
    main()
