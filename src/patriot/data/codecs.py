"""Training targets and their decoding, kept apart from the networks (mmpose's codecs, openpifpaf's
encoder/decoder split) so the top-down and bottom-up pipelines share them.

- :class:`HeatmapCodec`: keypoints in a crop ↔ one Gaussian heatmap per keypoint at a stride, with
  sub-pixel decoding: ``"dark"`` (Zhang et al., *Distribution-Aware Coordinate Representation*,
  CVPR 2020: Taylor expansion of the log-heatmap at its peak), ``"quadratic"`` (a parabola through
  the peak and its neighbours on each axis) or ``"argmax"`` (the integer peak, what the paper used).
- :class:`YawBinCodec`: yaw ↔ overlapping bins plus an in-bin offset (the MultiBin encoding of
  Mousavian et al., *3D Bounding Box Estimation Using Deep Learning and Geometry*, CVPR 2017).

Pixel convention (SPEC 1): pixel (0, 0) is the centre of the top-left pixel, in the crop and in the
heatmap. Heatmap cell j covers crop pixels [j·s − ½, (j+1)·s − ½), so crop u ↔ heatmap
(u + ½)/s − ½.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from patriot.choices import REFINEMENTS, Refinement
from patriot.records import wrap_deg


@dataclass(frozen=True)
class HeatmapCodec:
    """Keypoints (k, 2) in crop pixels ↔ heatmaps (k, H, W) at ``stride``.

    input_size: crop (width, height) in pixels; stride: crop pixels per heatmap cell; sigma: the
    Gaussian's standard deviation in heatmap cells.
    """

    input_size: tuple[int, int] = (256, 256)
    stride: int = 4
    sigma: float = 2.0

    @property
    def heatmap_size(self) -> tuple[int, int]:
        """(width, height) of a heatmap in cells."""
        return (self.input_size[0] // self.stride, self.input_size[1] // self.stride)

    def to_heatmap(self, xy: np.ndarray) -> np.ndarray:
        """Crop pixels (..., 2) → heatmap cells (..., 2)."""
        return (np.asarray(xy, dtype=float) + 0.5) / self.stride - 0.5

    def from_heatmap(self, xy: np.ndarray) -> np.ndarray:
        """Heatmap cells (..., 2) → crop pixels (..., 2)."""
        return (np.asarray(xy, dtype=float) + 0.5) * self.stride - 0.5

    def encode(self, keypoints: np.ndarray, visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unnormalised Gaussians centred at the exact sub-pixel keypoint (no rounding bias).

        keypoints: (k, 2) crop pixels; visible: (k,) bool (labelled and to be learnt).
        Returns heatmaps (k, H, W) float32 with peak value 1 and weights (k,) float32: 0 for a
        keypoint that is not visible or whose peak lies more than 3σ outside the heatmap.
        """
        width, height = self.heatmap_size
        centres = self.to_heatmap(np.asarray(keypoints, dtype=float).reshape(-1, 2))
        visible = np.asarray(visible, dtype=bool).reshape(-1)
        xs = np.arange(width, dtype=float)
        ys = np.arange(height, dtype=float)
        gx = np.exp(-((xs[None, :] - centres[:, :1]) ** 2) / (2 * self.sigma**2))  # (k, W)
        gy = np.exp(-((ys[None, :] - centres[:, 1:]) ** 2) / (2 * self.sigma**2))  # (k, H)
        heatmaps = gy[:, :, None] * gx[:, None, :]
        margin = 3 * self.sigma
        inside = (
            (centres[:, 0] >= -margin)
            & (centres[:, 0] <= width - 1 + margin)
            & (centres[:, 1] >= -margin)
            & (centres[:, 1] <= height - 1 + margin)
        )
        weights = (visible & inside & np.isfinite(centres).all(axis=1)).astype(np.float32)
        heatmaps[weights == 0] = 0.0
        return heatmaps.astype(np.float32), weights

    def decode(self, heatmaps: np.ndarray, refine: Refinement = "dark") -> tuple[np.ndarray, np.ndarray]:
        """Heatmaps (..., k, H, W) → keypoints (..., k, 2) in crop pixels and confidences (..., k).

        The confidence is the heatmap's peak value clipped to [0, 1] (a trained network's peak
        approximates the target's 1 where it is sure).
        """
        if refine not in REFINEMENTS:
            raise ValueError(f"refine must be one of {REFINEMENTS}, got {refine!r}")
        heatmaps = np.asarray(heatmaps, dtype=np.float32)
        *lead, height, width = heatmaps.shape
        flat = heatmaps.reshape(-1, height, width)
        index = flat.reshape(len(flat), -1).argmax(axis=1)
        peak_y, peak_x = np.divmod(index, width)
        confidence = flat.reshape(len(flat), -1).max(axis=1)
        cells = np.stack([peak_x, peak_y], axis=1).astype(float)
        if refine != "argmax" and height >= 3 and width >= 3:
            # the 3×3 stencil around the peak, moved inside at the border (exact for a Gaussian anyway)
            centre_x, centre_y = np.clip(peak_x, 1, width - 2), np.clip(peak_y, 1, height - 2)
            refined = (
                dark_offsets(flat, centre_x, centre_y, self.sigma)
                if refine == "dark"
                else _quadratic_offsets(flat, centre_x, centre_y)
            )
            cells = np.stack([centre_x, centre_y], axis=1) + refined
        xy = self.from_heatmap(cells).reshape(*lead, 2)
        return xy, np.clip(confidence, 0.0, 1.0).reshape(lead)


def _neighbourhood(maps: np.ndarray, centre_x: np.ndarray, centre_y: np.ndarray) -> np.ndarray:
    """The 3×3 values around each centre (n, 3, 3); centres lie at least one cell inside."""
    rows = centre_y[:, None, None] + np.arange(-1, 2)[None, :, None]
    cols = centre_x[:, None, None] + np.arange(-1, 2)[None, None, :]
    return maps[np.arange(len(maps))[:, None, None], rows, cols]


def _quadratic_offsets(maps: np.ndarray, centre_x: np.ndarray, centre_y: np.ndarray) -> np.ndarray:
    """Per-axis parabola vertex through the centre value and its two neighbours, (n, 2) cells from
    the centre."""
    patch = _neighbourhood(maps, centre_x, centre_y).astype(float)
    offsets = np.zeros((len(maps), 2))
    for axis, (before, centre, after) in enumerate(
        ((patch[:, 1, 0], patch[:, 1, 1], patch[:, 1, 2]), (patch[:, 0, 1], patch[:, 1, 1], patch[:, 2, 1]))
    ):
        curvature = before - 2 * centre + after
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(curvature < 0, 0.5 * (before - after) / curvature, 0.0)
        offsets[:, axis] = np.clip(step, -1.5, 1.5)
    return offsets


def dark_offsets(maps: np.ndarray, centre_x: np.ndarray, centre_y: np.ndarray, sigma: float) -> np.ndarray:
    """DARK: smooth each map with the training Gaussian (OpenCV), take the log and one Newton step
    ``−H⁻¹∇`` from the stencil centre (the integer peak, moved inside at the border), with central
    differences; (n, 2) offsets in cells. Peaks closer to the border than the kernel's radius use
    the unsmoothed map.

    On a noise-free Gaussian heatmap the log is an exact quadratic, so the step lands on the centre.
    """
    kernel = 2 * math.ceil(3 * sigma) + 1
    smoothed = np.empty_like(maps)
    for i, heatmap in enumerate(maps):
        peak = heatmap.max()
        blurred = cv2.GaussianBlur(heatmap, (kernel, kernel), sigma, borderType=cv2.BORDER_CONSTANT)
        smoothed[i] = blurred * (peak / max(float(blurred.max()), 1e-12))
    # Near the border the blur sees zeros where the Gaussian goes on: use the raw map there.
    radius = kernel // 2
    height, width = maps.shape[1:]
    near_border = (
        (centre_x < radius)
        | (centre_y < radius)
        | (centre_x >= width - radius)
        | (centre_y >= height - radius)
    )
    smoothed[near_border] = maps[near_border]
    log_maps = np.log(np.maximum(smoothed.astype(float), 1e-10))
    p = _neighbourhood(log_maps, centre_x, centre_y)
    dx = 0.5 * (p[:, 1, 2] - p[:, 1, 0])
    dy = 0.5 * (p[:, 2, 1] - p[:, 0, 1])
    dxx = p[:, 1, 2] - 2 * p[:, 1, 1] + p[:, 1, 0]
    dyy = p[:, 2, 1] - 2 * p[:, 1, 1] + p[:, 0, 1]
    dxy = 0.25 * (p[:, 2, 2] - p[:, 2, 0] - p[:, 0, 2] + p[:, 0, 0])
    det = dxx * dyy - dxy**2
    good = (det > 1e-12) & (dxx < 0)
    safe = np.where(good, det, 1.0)
    step_x = np.where(good, -(dyy * dx - dxy * dy) / safe, 0.0)
    step_y = np.where(good, -(dxx * dy - dxy * dx) / safe, 0.0)
    return np.clip(np.stack([step_x, step_y], axis=1), -1.5, 1.5)


@dataclass(frozen=True)
class YawBinCodec:
    """Yaw (degrees) ↔ ``num_bins`` overlapping bins + a normalised in-bin offset per bin.

    Bin i is centred at ``i · 360/num_bins`` and spans ± ``half_width`` degrees, where
    half_width = (180/num_bins)·(1 + overlap): with overlap > 0 every angle lies in one or two bins,
    so a yaw near a bin edge still has a bin that sees it from inside.
    """

    num_bins: int = 8
    overlap: float = 0.5

    @property
    def centres(self) -> np.ndarray:
        """(num_bins,) bin centres in degrees, wrapped to (-180, 180]."""
        return wrap_deg(np.arange(self.num_bins) * 360.0 / self.num_bins)

    @property
    def half_width(self) -> float:
        return 180.0 / self.num_bins * (1.0 + self.overlap)

    def encode(self, yaw_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """yaw (n,) degrees → (label (n,) int: the nearest bin, covered (n, B) float32 0/1: the bins
        whose span holds the yaw, offset (n, B) float32: (yaw − centre)/half_width, in [-1, 1]
        where covered)."""
        yaw = np.asarray(yaw_deg, dtype=float).reshape(-1)
        delta = wrap_deg(yaw[:, None] - self.centres[None, :])
        covered = np.abs(delta) <= self.half_width
        label = np.abs(delta).argmin(axis=1)
        offset = np.clip(delta / self.half_width, -1.0, 1.0)
        return label, covered.astype(np.float32), offset.astype(np.float32)

    def decode(self, logits: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bin logits (n, B) and offsets (n, B) → yaw (n,) degrees in (-180, 180] and the winning
        bin's softmax probability (n,) as the confidence."""
        logits = np.asarray(logits, dtype=float).reshape(-1, self.num_bins)
        offsets = np.asarray(offsets, dtype=float).reshape(-1, self.num_bins)
        shifted = np.exp(logits - logits.max(axis=1, keepdims=True))
        probability = shifted / shifted.sum(axis=1, keepdims=True)
        best = probability.argmax(axis=1)
        rows = np.arange(len(best))
        offset = np.clip(offsets[rows, best], -1.0, 1.0)
        yaw = wrap_deg(self.centres[best] + offset * self.half_width)
        return yaw, probability[rows, best]
