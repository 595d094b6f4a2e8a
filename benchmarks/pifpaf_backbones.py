"""The ``pifpaf`` network on its two backbones, side by side: accuracy on a validation set and the
network's time per camera frame on this machine, measured in one run.

    PYTHONPATH=src .venv/bin/python benchmarks/pifpaf_backbones.py --val runs/dataC/val \\
        --threads 1 --repeats 7 --out benchmarks/results/pifpaf_backbones.json

For each checkpoint (default: the shipped ``pifpaf.pt``, on the top-down HRNet-W18-small-v2 at
960×544, and ``pifpaf_shufflenet.pt``, on a ShuffleNetV2 ×1.0 at 640×352):

- ``network_ms``: the median wall time of one network pass on one frame at the checkpoint's own
  input size (the pipeline's pass; batch 1, ``--threads`` torch threads), the checkpoints timed in
  turns so that the load of other jobs falls on both alike; ``network_ratio``: each one's time over
  the first checkpoint's;
- the validation numbers of :meth:`patriot.training.tasks_bottomup.BottomUpTask.validate`, the
  code ``patriot train`` validates with, on the same ``--val-limit`` frames of ``--val`` for both:
  OKS AP / AP50 (pycocotools, the keypoint file's sigmas), the kept instances' keypoint error
  (median / p95 px), and the instance selection's recall, false instances a frame and F1 at the
  ``min_score`` its sweep chooses.

The pipelines' poses on a scenario come from ``patriot eval DIR --pipelines pifpaf [--checkpoint
CKPT]`` (docs/results.md). The time here is the network's alone; decoding, grouping, the solver and
the outline stage come on top (``benchmarks/bottomup.py``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import torch

from patriot.data.coco_dataset import load_coco
from patriot.io import write_json
from patriot.models.checkpoint import load_model
from patriot.pipelines.weights import weights_dir
from patriot.training.tasks_bottomup import PifPafTask

KEPT = (
    "oks_AP",
    "oks_AP50",
    "px_median",
    "px_p95",
    "selection_min_score",
    "selection_recall",
    "selection_false_per_frame",
    "selection_f1",
)


def parse_checkpoints(text: str) -> list[tuple[str, Path]]:
    """``LABEL=PATH,...`` → [(label, path)]; each path must be a file."""
    out = []
    for item in text.split(","):
        label, _, path = item.partition("=")
        if not label or not path:
            raise SystemExit(f"--checkpoints {item!r}: expected LABEL=PATH")
        if not Path(path).is_file():
            raise SystemExit(f"--checkpoints {label}: no such file {path}")
        out.append((label, Path(path)))
    return out


def network_seconds(model: torch.nn.Module, size: tuple[int, int]) -> float:
    """One network pass on one random (1, 3, H, W) frame of ``size`` = (W, H); the values do not
    change the time of a convolutional network."""
    image = torch.rand(1, 3, size[1], size[0])
    start = time.perf_counter()
    with torch.inference_mode():
        model(image)
    return time.perf_counter() - start


def main() -> None:
    shipped = weights_dir()
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--checkpoints",
        type=parse_checkpoints,
        default=f"hrnet={shipped / 'pifpaf.pt'},shufflenet={shipped / 'pifpaf_shufflenet.pt'}",
        help="LABEL=PATH,... (default: the shipped HRNet and ShuffleNetV2 pifpaf)",
    )
    parser.add_argument("--val", type=Path, required=True, help="validation dataset (e.g. runs/dataC/val)")
    parser.add_argument(
        "--val-limit", type=int, default=60, help="validation frames (default 60, as patriot train)"
    )
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=7, help="timed passes per checkpoint (median)")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    val = load_coco(args.val)
    models = []
    for label, path in args.checkpoints:
        model, saved = load_model(path, "pifpaf")
        models.append((label, path, model, saved.model_config()))
    load_start = round(os.getloadavg()[0], 2)
    for _, _, model, config in models:  # warm-up: the first pass allocates
        network_seconds(model, config.input_size)
    times: dict[str, list[float]] = {label: [] for label, *_ in models}
    for _ in range(args.repeats):
        for label, _, model, config in models:
            times[label].append(network_seconds(model, config.input_size))
    rows = []
    for label, path, model, config in models:
        task = PifPafTask(val, val, config=config)
        metrics = task.validate(model, torch.device("cpu"), args.val_limit, progress=False)
        rows.append(
            {
                "label": label,
                "checkpoint": path.name,
                "backbone": config.backbone,
                "input": f"{config.input_size[0]}x{config.input_size[1]}",
                "fields_stride": config.stride,
                "parameters_m": round(sum(p.numel() for p in model.parameters()) / 1e6, 2),
                "network_ms": round(1000 * statistics.median(times[label]), 1),
                **{key: metrics[key] for key in KEPT if key in metrics},
            }
        )
        print(rows[-1], flush=True)
    for row in rows:
        row["network_ratio"] = round(row["network_ms"] / rows[0]["network_ms"], 3)
    result = {
        "threads": args.threads,
        "repeats": args.repeats,
        "torch": torch.__version__,
        "load_1min_start": load_start,
        "load_1min_end": round(os.getloadavg()[0], 2),
        "val": f"{args.val.parent.name}/{args.val.name}",
        "val_frames": args.val_limit,
        "backbones": rows,
    }
    if args.out:
        write_json(args.out, result)


if __name__ == "__main__":
    main()
