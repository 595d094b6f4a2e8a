"""Where does a pifpaf network lose its keypoints: in the CIF (where each keypoint is) or in the
decoding (which keypoints make an aircraft)? On whole validation frames at the network's input
size, for every labelled keypoint:

- **CIF peak**: the distance from the true keypoint to the maximum of its class and type's
  accumulated CIF map (:func:`patriot.data.fields_decoder.accumulate_cif`, not clipped at 1, so
  that a confidence firing over a whole aircraft still has a peak) within ±``--window`` input
  px, and that map's value there (≈ 1: seen by the cells around one keypoint; more: by more
  cells). This is what the CIF alone localises, before any grouping.
- **any instance**: the nearest decoded keypoint of the same type in any raw decoded instance
  of the right class (no instance selection): what a perfect grouping of the decoder's keypoints
  could reach.
- **best raw instance**: each labelled aircraft's best raw decoded instance of its class (the
  lowest median keypoint distance, counted within 10 px): the CAF's grouping before selection.
- **matched instance**: each labelled aircraft's best kept instance (the checkpoint's selection;
  any class; the one with the lowest median keypoint distance): the decoder's real output, with
  the fraction of aircraft matched within 10 px median and of those with the right class.

References/README.md, "pifpaf on the top-down hrnet".

    .venv/bin/python references/pifpaf_field_probe.py runs/weights_pt1/pifpaf.pt runs/dataC/val
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from patriot.data.coco_dataset import load_coco
from patriot.data.crops import apply_affine
from patriot.data.fields import FieldCodec
from patriot.data.fields_decoder import DecodeOptions, accumulate_cif, decode_to_pixels
from patriot.models.checkpoint import load_model
from patriot.models.pifpaf import decode_pifpaf, network_fields
from patriot.training.tasks_bottomup import FullFrameDataset, PifPafTask

MATCHED_PX = 10.0  # an aircraft counts as found when its best instance's median error is below this


def cif_peak(hr: np.ndarray, xy: np.ndarray, stride: int, factor: int, window: float) -> tuple[float, float]:
    """(distance px, map value) of the maximum of ``hr`` (H·f, W·f) within ±window px of xy (2,)."""
    to_hr = factor / stride  # input px → hr cells (both pixel-centre conventions)
    centre = (xy + 0.5) * to_hr - 0.5
    radius = int(np.ceil(window * to_hr))
    cx, cy = np.round(centre).astype(int)
    y0, x0 = max(0, cy - radius), max(0, cx - radius)
    patch = hr[y0 : cy + radius + 1, x0 : cx + radius + 1]
    if patch.size == 0:
        return float("nan"), 0.0
    py, px = np.unravel_index(patch.argmax(), patch.shape)
    peak = (np.array([px + x0, py + y0]) + 0.5) / to_hr - 0.5
    return float(np.hypot(*(peak - xy))), float(patch[py, px])


def best_instance(candidates: np.ndarray, truth: np.ndarray, visible: np.ndarray) -> tuple[int, np.ndarray]:
    """The candidate (n, k, 2) with the lowest median distance to the visible true keypoints
    (k, 2) and its distances (v,) (NaN where it misses one), or (-1, empty) when none is within
    MATCHED_PX."""
    gaps = np.linalg.norm(candidates[:, visible] - truth[visible], axis=-1)  # (n, v)
    medians = np.array([np.nanmedian(g) if np.isfinite(g).any() else np.inf for g in gaps])
    if len(medians) == 0 or medians.min() > MATCHED_PX:
        return -1, np.empty(0)
    best = int(medians.argmin())
    return best, gaps[best]


def summary(name: str, errors: list[float]) -> str:
    e = np.asarray([x for x in errors if np.isfinite(x)])
    if len(e) == 0:
        return f"{name}: none"
    return (
        f"{name}: median {np.median(e):.1f} px, within 2 px {np.mean(e <= 2):.0%}, within 4 px "
        f"{np.mean(e <= 4):.0%}, p90 {np.percentile(e, 90):.1f} px, {len(e)} keypoints"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("checkpoint", help="a pifpaf checkpoint or exported weights")
    parser.add_argument("data", help="a rendered COCO directory (e.g. runs/dataC/val)")
    parser.add_argument("--frames", type=int, default=20, help="frames probed (every 3rd)")
    parser.add_argument("--window", type=float, default=24.0, help="CIF peak search, ± input px")
    args = parser.parse_args()
    torch.set_num_threads(1)
    data = load_coco(args.data)
    model, saved = load_model(args.checkpoint, "pifpaf", torch.device("cpu"))
    config = saved.model_config()
    dataset = FullFrameDataset(
        data, config.classes, config.input_size, PifPafTask(data, config=config).encode
    )
    codec = FieldCodec(config.input_size, config.stride, config.skeleton, config.sigmas, config.radius)
    options = DecodeOptions()
    cif_errors, cif_values, any_errors, matched_errors = [], [], [], []
    aircraft = found = right_class = raw_found = 0
    raw_errors: list[float] = []
    for index in range(0, min(3 * args.frames, len(dataset)), 3):
        item = dataset[(0, index)]
        keypoints, classes, _ = dataset.labels(dataset.image_ids[index])
        xy = apply_affine(item["affine"].numpy(), keypoints[..., :2])
        visible = keypoints[..., 2] >= 1
        with torch.no_grad():
            outputs = model(item["image"][None])
        raw = {}
        for c in set(classes.tolist()):
            fields = network_fields(outputs, 0, c, config.num_keypoints)
            hr = accumulate_cif(fields, options, saturate=False)
            raw[c] = decode_to_pixels(fields, codec, options)[0]  # (n, k, 2), NaN where missing
            for i in np.flatnonzero(classes == c):
                for j in np.flatnonzero(visible[i]):
                    distance, value = cif_peak(hr[j], xy[i, j], config.stride, options.hr_factor, args.window)
                    cif_errors.append(distance)
                    cif_values.append(value)
                    candidates = raw[c][:, j] if len(raw[c]) else np.empty((0, 2))
                    gaps = np.linalg.norm(candidates - xy[i, j], axis=-1)
                    any_errors.append(float(np.nanmin(gaps)) if np.isfinite(gaps).any() else float("nan"))
        kept = decode_pifpaf(outputs, 0, config)
        for i in range(len(xy)):
            if not visible[i].any():
                continue
            aircraft += 1
            raw_best, raw_gaps = best_instance(raw[classes[i]], xy[i], visible[i])
            if raw_best >= 0:
                raw_found += 1
                raw_errors += [float(g) for g in raw_gaps if np.isfinite(g)]
            best, gaps = best_instance(kept.keypoints, xy[i], visible[i])
            if best < 0:
                continue
            found += 1
            right_class += kept.classes[best] == config.classes[classes[i]]
            matched_errors += [float(g) for g in gaps if np.isfinite(g)]
    print(
        f"{args.checkpoint} on {args.data}: {aircraft} labelled aircraft in {min(args.frames, len(dataset))} frames"
    )
    print(summary(f"CIF peak (±{args.window:.0f} px)", cif_errors))
    print(
        f"CIF map at the peak: median {np.median(cif_values):.2f}, ≥ 0.5 for "
        f"{np.mean(np.array(cif_values) >= 0.5):.0%}, > 1 for {np.mean(np.array(cif_values) > 1):.0%}"
    )
    print(summary("any raw instance, same class and type", any_errors))
    print(
        f"raw instances of the right class: {raw_found}/{aircraft} aircraft within {MATCHED_PX:.0f} px median"
    )
    print(summary("best raw instance", raw_errors))
    print(
        f"kept instances: {found}/{aircraft} aircraft within {MATCHED_PX:.0f} px median "
        f"({right_class} of them the right class)"
    )
    print(summary("matched instance", matched_errors))


if __name__ == "__main__":
    main()
