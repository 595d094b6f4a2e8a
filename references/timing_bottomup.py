"""Time the bottom-up models on this machine per camera frame: the network pass (random weights:
the time does not depend on the values, nor on the aircraft in view) and the decoding, whose cost
does grow with the aircraft — measured on the exact targets of 2 and of 40 F/A-18s projected
through the island rig's pano_2 camera (a crowded deck), the fields a well-trained network
approaches. Also one training step (batch 1).

    .venv/bin/python references/timing_bottomup.py --threads 1 --out references/results/timing_bottomup.json
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np
import torch

from patriot.assets import load_aircraft, load_rig
from patriot.commands.train import frame_size
from patriot.data.codecs import HeatmapCodec
from patriot.data.fields import FieldCodec, decode_to_pixels
from patriot.data.tags import group_by_tags, multi_instance_heatmaps
from patriot.geometry.camera import in_image, project_points
from patriot.models.higherhrnet import HigherHRNet, HigherHRNetConfig, higherhrnet_loss
from patriot.models.pifpaf import PifPaf, PifPafConfig, pifpaf_loss


def median_seconds(work: Callable[[], object], repeats: int) -> float:
    work()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def crowded_deck(count: int, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``count`` F/A-18s on a grid in pano_2's view (most in view first), in a frame of ``size``:
    keypoints (n, 17, 2) px, visible (n, 17)."""
    camera = next(c for c in load_rig("island") if c.name == "pano_2")
    model = load_aircraft("fa18")
    scale = size[0] / camera.width
    found = []
    for x in np.arange(215.0, 300.0, 11.0):
        for y in np.arange(0.0, 50.0, 9.0):
            yaw = math.radians((x * 7 + y * 13) % 360)
            c, s = math.cos(yaw), math.sin(yaw)
            points = model.points("folded") @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1.0]]) + [x, y, 0.0]
            pixels, depth = project_points(camera, points)
            visible = in_image(camera, pixels, depth)
            found.append((visible.sum(), (pixels + 0.5) * scale - 0.5, visible))
    found.sort(key=lambda item: -item[0])
    chosen = found[:count]
    return np.stack([c[1] for c in chosen]), np.stack([c[2] for c in chosen])


def pifpaf_step(model: torch.nn.Module, image: torch.Tensor, cif: torch.Tensor, caf: torch.Tensor) -> None:
    loss, _ = pifpaf_loss(model(image), cif, caf)
    loss.backward()


def higherhrnet_step(model: torch.nn.Module, image: torch.Tensor, batch: dict[str, torch.Tensor]) -> None:
    loss, _ = higherhrnet_loss(model(image), batch)
    loss.backward()


def time_width(width: int, repeats: int) -> dict[str, float | int | str]:
    """One row: network, decoding at 2 and 40 aircraft and a training step at input ``width``."""
    fa18 = load_aircraft("fa18")
    size = frame_size(width)
    image = torch.rand(1, 3, size[1], size[0])
    pifpaf = PifPaf(PifPafConfig(input_size=size)).eval()
    higher = HigherHRNet(HigherHRNetConfig(input_size=size)).eval()
    row: dict[str, float | int | str] = {"input": f"{size[0]}x{size[1]}", "threads": torch.get_num_threads()}
    with torch.no_grad():
        row["pifpaf_network_s"] = median_seconds(partial(pifpaf, image), repeats)
        row["higherhrnet_network_s"] = median_seconds(partial(higher, image), repeats)
    codec = FieldCodec(size, 8, tuple(fa18.skeleton), tuple(fa18.sigmas))
    high, low = HeatmapCodec(size, 2, 2.0), HeatmapCodec(size, 4, 2.0)
    for count in (2, 40):
        keypoints, visible = crowded_deck(count, size)
        row[f"aircraft_in_view_{count}"] = int((visible.sum(1) > 0).sum())
        fields = codec.target_fields(*codec.encode(keypoints, visible))
        row[f"pifpaf_decode_{count}_s"] = median_seconds(partial(decode_to_pixels, fields, codec), repeats)
        heatmaps = multi_instance_heatmaps(high, keypoints, visible)
        tags = np.zeros((17, *low.heatmap_size[::-1]), np.float32)  # each aircraft's tag around its keypoints
        for j in range(17):
            for i, (cx, cy) in enumerate(np.round(low.to_heatmap(keypoints[:, j])).astype(int)):
                if 0 <= cx < tags.shape[2] and 0 <= cy < tags.shape[1]:
                    tags[j, max(cy - 2, 0) : cy + 3, max(cx - 2, 0) : cx + 3] = 3.0 * i
        row[f"higherhrnet_group_{count}_s"] = median_seconds(
            partial(group_by_tags, heatmaps, tags, high, low), repeats
        )
    keypoints, visible = crowded_deck(4, size)
    cif, caf = (torch.from_numpy(t)[None] for t in codec.encode(keypoints, visible))
    row["pifpaf_train_step_s"] = median_seconds(
        partial(pifpaf_step, pifpaf.train(), image, cif, caf), repeats
    )
    batch = {
        "heatmaps_low": torch.from_numpy(multi_instance_heatmaps(low, keypoints, visible))[None],
        "heatmaps_high": torch.from_numpy(multi_instance_heatmaps(high, keypoints, visible))[None],
        "tag_index": torch.zeros(1, 4, 17, dtype=torch.int64),
        "tag_valid": torch.ones(1, 4, 17, dtype=torch.bool),
    }
    row["higherhrnet_train_step_s"] = median_seconds(
        partial(higherhrnet_step, higher.train(), image, batch), repeats
    )
    return {k: round(v, 4) if isinstance(v, float) else v for k, v in row.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--widths", default="640,960")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    results = []
    for width in (int(w) for w in args.widths.split(",")):
        results.append(time_width(width, args.repeats))
        print(json.dumps(results[-1]))
    if args.out:
        args.out.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
