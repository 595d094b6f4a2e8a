"""Flip testing for top-down keypoints: run the network on the crop and on its mirror image, map
the mirror's keypoints back (x → W − 1 − x, left/right keypoints swapped by the keypoint file's
flip pairs) and average the two estimates. The two passes' errors are partly independent, so the
average is closer to the truth (the standard HRNet test-time augmentation; here keypoints are
averaged after decoding instead of heatmaps before it, which needs no half-cell shift of the
mirrored heatmaps).
"""

from __future__ import annotations

import numpy as np


def unflip_keypoints(
    xy: np.ndarray, confidence: np.ndarray, width: int, permutation: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints decoded on mirrored crops → the unmirrored crops' keypoints.

    xy: (n, k, 2) crop pixels (pixel centres at integers) on crops ``width`` px wide, mirrored
    left-right; confidence: (n, k); permutation: (k,) keypoint j of the crop is keypoint
    permutation[j] of its mirror. Returns xy (n, k, 2) and confidence (n, k).
    """
    out = np.asarray(xy, dtype=float)[:, permutation].copy()
    out[..., 0] = (width - 1) - out[..., 0]
    return out, np.asarray(confidence)[:, permutation]


def merge_estimates(
    xy: np.ndarray,
    confidence: np.ndarray,
    other_xy: np.ndarray,
    other_confidence: np.ndarray,
    max_disagreement_px: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Two estimates of the same keypoints (n, k, 2) / (n, k) → one: the confidence-weighted mean
    where they agree within ``max_disagreement_px``, else the more confident of the two (a mirror
    pass that jumped to another peak is not averaged in). The merged confidence is the mean of
    the two where they agree, the winner's otherwise."""
    xy, other_xy = np.asarray(xy, dtype=float), np.asarray(other_xy, dtype=float)
    a, b = np.asarray(confidence, dtype=float), np.asarray(other_confidence, dtype=float)
    agree = np.linalg.norm(xy - other_xy, axis=-1) <= max_disagreement_px
    total = np.maximum(a + b, 1e-12)
    mean_xy = (xy * a[..., None] + other_xy * b[..., None]) / total[..., None]
    best_xy = np.where((a >= b)[..., None], xy, other_xy)
    merged_xy = np.where(agree[..., None], mean_xy, best_xy)
    merged_confidence = np.where(agree, 0.5 * (a + b), np.maximum(a, b))
    return merged_xy, merged_confidence
