"""How far has a HigherHRNet got? For a few validation frames: its stride-4 heatmaps' mean at the
keypoints (target > 0.5; 1 is a perfect fit, 0 the all-zero plateau) and their maximum anywhere,
at both resolutions; the tag mean ± spread of each labelled aircraft (instances apart by ≥ 1 and
spreads well under 1 group cleanly); and, over all probed keypoints, the local peak error: the
distance from each true keypoint to its channel's maximum within ±6 cells (random: ≈ 15 px).
References/README.md, "HigherHRNet's first CPU run" and "HigherHRNet from the top-down hrnet".

    .venv/bin/python references/higherhrnet_heatmap_probe.py runs/weights_td3/higherhrnet.pt runs/dataC/val
    # step 0 of a run started with --init-backbone: the top-down weights on whole frames at 960 px
    .venv/bin/python references/higherhrnet_heatmap_probe.py src/patriot/weights/hrnet.pt runs/dataC/val \\
        --from-topdown --width 960
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from patriot.data.coco_dataset import load_coco
from patriot.models.checkpoint import load_checkpoint, load_model
from patriot.models.higherhrnet import HigherHRNet, HigherHRNetConfig, start_from_topdown
from patriot.training.tasks import aircraft_category_names
from patriot.training.tasks_bottomup import FullFrameDataset, HigherHRNetTask

HEIGHTS = {640: 352, 960: 544, 1280: 736}  # the frame's 16:9 at multiples of 32
WINDOW = 6  # cells each way of the local peak search


def network(args: argparse.Namespace, data) -> tuple[torch.nn.Module, HigherHRNetConfig]:
    if not args.from_topdown:
        model, saved = load_model(args.checkpoint, "higherhrnet", torch.device("cpu"))
        return model, saved.model_config()
    config = HigherHRNetConfig(
        classes=tuple(aircraft_category_names(data)), input_size=(args.width, HEIGHTS[args.width])
    )
    torch.manual_seed(0)
    model = HigherHRNet(config)
    start_from_topdown(model, load_checkpoint(args.checkpoint, "hrnet").state_dict)
    return model.eval(), config


def local_peak_errors(predicted: np.ndarray, target: np.ndarray, stride: int) -> list[float]:
    """Input-px distance from each target peak (> 0.99) to the predicted maximum of its channel
    within ±WINDOW cells; predicted/target (C·k, h, w)."""
    errors = []
    for channel in range(len(target)):
        for y, x in zip(*np.nonzero(target[channel] > 0.99), strict=True):
            y0, x0 = max(0, y - WINDOW), max(0, x - WINDOW)
            window = predicted[channel, y0 : y + WINDOW + 1, x0 : x + WINDOW + 1]
            py, px = np.unravel_index(window.argmax(), window.shape)
            errors.append(stride * float(np.hypot(py + y0 - y, px + x0 - x)))
    return errors


def tag_summary(tags: torch.Tensor, index: torch.Tensor, valid: torch.Tensor) -> str:
    """'mean±std' of each labelled aircraft's tags at its keypoints; tags (k, h, w)."""
    flat = tags.reshape(len(tags), -1)
    parts = []
    for cells, found in zip(index, valid, strict=True):
        if found.sum() > 1:
            values = flat[found.nonzero()[:, 0], cells[found]]
            parts.append(f"{values.mean().item():.2f}±{values.std().item():.2f}")
    return " ".join(parts) or "—"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("checkpoint", help="a higherhrnet checkpoint (or, with --from-topdown, an hrnet one)")
    parser.add_argument("data")
    parser.add_argument("--frames", type=int, default=12, help="frames probed (every 5th)")
    parser.add_argument("--from-topdown", action="store_true", help="a higherhrnet started from this hrnet")
    parser.add_argument("--width", type=int, choices=sorted(HEIGHTS), default=960, help="with --from-topdown")
    args = parser.parse_args()
    torch.set_num_threads(1)
    data = load_coco(args.data)
    model, config = network(args, data)
    dataset = FullFrameDataset(
        data, config.classes, config.input_size, HigherHRNetTask(data, config=config).encode
    )
    errors: list[float] = []
    for index in range(0, 5 * args.frames, 5):
        item = dataset[(0, index)]
        with torch.no_grad():
            outputs = model(item["image"][None])
        for key in ("heatmaps_low", "heatmaps_high"):
            predicted, target = outputs[key][0].float(), torch.as_tensor(item[key])
            at = predicted[target > 0.5]
            value = f"{at.mean().item():.3f}" if len(at) else "—"
            print(f"frame {index} {key}: at the keypoints {value}, max {predicted.max().item():.3f}")
        print(f"frame {index} tags: {tag_summary(outputs['tags'][0], item['tag_index'], item['tag_valid'])}")
        errors += local_peak_errors(
            outputs["heatmaps_low"][0].numpy(), item["heatmaps_low"].numpy(), config.strides[0]
        )
    errors_px = np.array(errors)
    print(
        f"local peak error (stride 4, ±{WINDOW} cells): median {np.median(errors_px):.1f} px, "
        f"within 4 px {np.mean(errors_px <= 4):.0%}, {len(errors_px)} keypoints"
    )


if __name__ == "__main__":
    main()
