"""Associative embedding for the bottom-up ``higherhrnet`` pipeline (Newell et al., *Associative
Embedding: End-to-End Learning for Joint Detection and Grouping*, 2017; Cheng et al.,
*HigherHRNet*, CVPR 2020), written from the papers.

- Targets: one Gaussian heatmap per keypoint type holding every instance (the maximum of each
  instance's :class:`patriot.data.codecs.HeatmapCodec` target), and for the tag loss the flat
  tag-map index of each instance's visible keypoints (:func:`tag_indices`).
- Loss (:func:`associative_embedding_loss`): *pull* — the variance of an instance's tags around
  their mean; *push* between the mean tags of different instances, either the paper's
  ``exp(−(m_i − m_j)²/2)`` or CornerNet's hinge ``max(0, 1 − |m_i − m_j|)`` (Law & Deng,
  *CornerNet*, ECCV 2018). The exponential's gradient vanishes where the tags agree, and a fresh
  tag head starts there: pull flattens it and nothing pushes back (the first run from the top-down
  backbone: every instance's tags 0.00–0.05 ± 0.06 after 130 steps, push at its maximum 1). The
  hinge pushes with unit slope until the means are 1 apart; it is the default.
- Grouping (:func:`group_by_tags`): peaks per keypoint type (local maxima,
  :func:`scipy.ndimage.maximum_filter`), sub-pixel refined by the DARK step of
  :mod:`patriot.data.codecs` on a patch around each peak; each peak's tag is read bilinearly
  (:func:`scipy.ndimage.map_coordinates`). Keypoint types are taken in turn and their peaks matched
  to the instances so far by the Hungarian method (:func:`scipy.optimize.linear_sum_assignment`) on
  ``tag distance − score_weight · heatmap score``; a peak farther than ``tag_threshold`` from every
  instance starts a new one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from scipy import ndimage
from scipy.optimize import linear_sum_assignment

from patriot.choices import PUSH_LOSSES, TagPush
from patriot.data.codecs import HeatmapCodec, dark_offsets


def multi_instance_heatmaps(codec: HeatmapCodec, keypoints: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """keypoints (n, k, 2) px, visible (n, k) → (k, H, W) float32: the per-pixel maximum of the
    instances' Gaussians (HigherHRNet's target; a sum would merge nearby peaks)."""
    width, height = codec.heatmap_size
    keypoints = np.asarray(keypoints, dtype=float)
    out = np.zeros((keypoints.shape[1], height, width), np.float32)
    for xy, vis in zip(keypoints, np.asarray(visible, dtype=bool), strict=True):
        heatmaps, _ = codec.encode(xy, vis)
        np.maximum(out, heatmaps, out=out)
    return out


def tag_indices(
    codec: HeatmapCodec, keypoints: np.ndarray, visible: np.ndarray, max_instances: int
) -> tuple[np.ndarray, np.ndarray]:
    """Where each instance's tags are read: (max_instances, k) flat indices into the (H·W) tag map
    at ``codec``'s stride and (max_instances, k) bool validity (visible and inside the map)."""
    width, height = codec.heatmap_size
    keypoints = np.asarray(keypoints, dtype=float)
    k = keypoints.shape[1] if keypoints.ndim == 3 else 0
    index = np.zeros((max_instances, max(k, 1)), np.int64)[:, :k]
    valid = np.zeros((max_instances, max(k, 1)), bool)[:, :k]
    if k == 0:
        return index, valid
    cells = np.round(codec.to_heatmap(keypoints[:max_instances])).astype(int)  # (n, k, 2)
    inside = (cells[..., 0] >= 0) & (cells[..., 0] < width) & (cells[..., 1] >= 0) & (cells[..., 1] < height)
    n = len(cells)
    valid[:n] = np.asarray(visible, bool)[:max_instances] & inside
    index[:n] = np.where(valid[:n], cells[..., 1] * width + cells[..., 0], 0)
    return index, valid


def associative_embedding_loss(
    tags: torch.Tensor, index: torch.Tensor, valid: torch.Tensor, push_loss: TagPush = "hinge"
) -> tuple[torch.Tensor, torch.Tensor]:
    """tags (b, k, H, W); index, valid (b, m, k) from :func:`tag_indices` → (pull, push), each
    averaged over the images (and, within an image, over instances / pairs of instances);
    ``push_loss``: "hinge" (CornerNet's, margin 1) or "exp" (the paper's)."""
    if push_loss not in PUSH_LOSSES:
        raise ValueError(f"push_loss must be one of {PUSH_LOSSES}, got {push_loss!r}")
    b, k = tags.shape[:2]
    flat = tags.reshape(b, k, -1)
    read = torch.gather(flat, 2, index.permute(0, 2, 1))  # (b, k, m)
    read = read.permute(0, 2, 1)  # (b, m, k)
    weight = valid.to(tags.dtype)
    count = weight.sum(-1)  # (b, m)
    present = count > 0
    mean = (read * weight).sum(-1) / count.clamp(min=1.0)
    pull_per = ((read - mean[..., None]) ** 2 * weight).sum(-1) / count.clamp(min=1.0)
    instances = present.sum(-1).to(tags.dtype)  # (b,)
    pull = (pull_per * present).sum(-1) / instances.clamp(min=1.0)
    pairs = present[:, :, None] & present[:, None, :]
    pairs = pairs & ~torch.eye(pairs.shape[-1], dtype=torch.bool, device=tags.device)[None]
    difference = mean[:, :, None] - mean[:, None, :]
    if push_loss == "exp":
        push_all = torch.exp(-0.5 * difference**2) * pairs
    else:
        push_all = torch.relu(1.0 - difference.abs()) * pairs
    push = push_all.sum((1, 2)) / pairs.sum((1, 2)).clamp(min=1).to(tags.dtype)
    return pull.mean(), push.mean()


@dataclass(frozen=True)
class GroupingOptions:
    """detection_threshold: least heatmap peak kept; tag_threshold: largest tag distance that joins
    an instance; score_weight: the heatmap score's weight in the Hungarian cost; nms_cells: the
    local-maximum window (heatmap cells); max_peaks: per keypoint type."""

    detection_threshold: float = 0.1
    tag_threshold: float = 1.0
    score_weight: float = 0.5
    nms_cells: int = 5
    max_peaks: int = 30
    min_keypoints: int = 3


def find_peaks(
    heatmaps: np.ndarray, codec: HeatmapCodec, options: GroupingOptions = GroupingOptions()
) -> list[tuple[np.ndarray, np.ndarray]]:
    """heatmaps (k, H, W) at ``codec``'s stride → per keypoint type (pixels (p, 2), scores (p,)),
    local maxima above the threshold, best first, DARK-refined."""
    heatmaps = np.asarray(heatmaps, dtype=np.float32)
    local_max = ndimage.maximum_filter(
        heatmaps, size=(1, options.nms_cells, options.nms_cells), mode="constant"
    )
    radius = math.ceil(3 * codec.sigma) + 2  # the DARK blur kernel's radius + the 3×3 stencil
    padded = np.pad(heatmaps, ((0, 0), (radius, radius), (radius, radius)))
    out = []
    for kind in range(len(heatmaps)):
        ys, xs = np.nonzero(
            (heatmaps[kind] == local_max[kind]) & (heatmaps[kind] >= options.detection_threshold)
        )
        scores = heatmaps[kind, ys, xs]
        order = np.argsort(-scores, kind="stable")[: options.max_peaks]
        ys, xs, scores = ys[order], xs[order], scores[order]
        if len(ys) == 0:
            out.append((np.zeros((0, 2)), np.zeros(0)))
            continue
        window = np.arange(-radius, radius + 1)
        patches = padded[kind][
            (ys[:, None, None] + radius + window[None, :, None]),
            (xs[:, None, None] + radius + window[None, None, :]),
        ]
        centre = np.full(len(ys), radius)
        offsets = dark_offsets(np.ascontiguousarray(patches), centre, centre, codec.sigma)
        cells = np.stack([xs, ys], 1) + offsets
        out.append((codec.from_heatmap(cells), np.clip(scores, 0.0, 1.0)))
    return out


def read_tags(tags: np.ndarray, codec: HeatmapCodec, pixels: np.ndarray) -> np.ndarray:
    """Bilinear tag values (p,) of map ``tags`` (H, W) at ``codec``'s stride at ``pixels`` (p, 2)."""
    cells = codec.to_heatmap(pixels).reshape(-1, 2)
    return ndimage.map_coordinates(tags, [cells[:, 1], cells[:, 0]], order=1, mode="nearest")


def group_by_tags(
    heatmaps: np.ndarray,
    tags: np.ndarray,
    heatmap_codec: HeatmapCodec,
    tag_codec: HeatmapCodec,
    options: GroupingOptions = GroupingOptions(),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """heatmaps (k, H, W) at heatmap_codec's stride, tags (k, h, w) at tag_codec's stride →
    keypoints (n, k, 2) px (NaN where missing), confidences (n, k) (0 = missing), scores (n,)
    (mean confidence of the found keypoints), best first."""
    peaks = find_peaks(heatmaps, heatmap_codec, options)
    k = len(peaks)
    keypoints: list[np.ndarray] = []
    confidence: list[np.ndarray] = []
    tag_sums: list[list[float]] = []
    for kind, (pixels, scores) in enumerate(peaks):
        if len(scores) == 0:
            continue
        values = read_tags(tags[kind], tag_codec, pixels)
        unmatched = set(range(len(scores)))
        if keypoints:
            means = np.array([np.mean(t) for t in tag_sums])
            distance = np.abs(values[:, None] - means[None, :])  # (peaks, instances)
            cost = distance - options.score_weight * scores[:, None]
            rows, cols = linear_sum_assignment(cost)
            for row, col in zip(rows, cols, strict=True):
                if distance[row, col] <= options.tag_threshold and confidence[col][kind] == 0:
                    keypoints[col][kind], confidence[col][kind] = pixels[row], scores[row]
                    tag_sums[col].append(float(values[row]))
                    unmatched.discard(row)
        for row in sorted(unmatched):
            xy = np.full((k, 2), np.nan)
            conf = np.zeros(k)
            xy[kind], conf[kind] = pixels[row], scores[row]
            keypoints.append(xy)
            confidence.append(conf)
            tag_sums.append([float(values[row])])
    keep = [i for i, c in enumerate(confidence) if (c > 0).sum() >= options.min_keypoints]
    if not keep:
        return np.zeros((0, k, 2)), np.zeros((0, k)), np.zeros(0)
    xy_out = np.stack([keypoints[i] for i in keep])
    conf_out = np.stack([confidence[i] for i in keep])
    scores_out = np.array([c[c > 0].mean() for c in conf_out])
    order = np.argsort(-scores_out, kind="stable")
    return xy_out[order], conf_out[order], scores_out[order]
