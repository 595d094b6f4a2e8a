"""Composite fields for the bottom-up ``pifpaf`` pipeline, written from the paper (Kreiss et al.,
*OpenPifPaf: Composite Fields for Semantic Keypoint Detection and Spatio-Temporal Association*,
2021), not from its code.

- **CIF** (composite intensity field), per keypoint type and field cell: a confidence that a
  keypoint lies near the cell, a 2-D regression from the cell to the keypoint, a spread ``b``
  (the Laplace loss's scale: how sure the regression is) and a scale (the keypoint's size).
- **CAF** (composite association field), per skeleton edge (a, b) and cell: a confidence that the
  cell lies on an edge of one instance, regressions to both of the edge's keypoints, their spreads
  and scales.

Encoding (:class:`FieldCodec`): a cell takes the nearest instance within ``radius`` cells (CIF:
nearest keypoint; CAF: nearest edge segment), so overlapping aircraft keep apart. The decoder is in :mod:`patriot.data.fields_decoder`.

Units: every regression, spread and scale in field cells; field cell j covers image pixels
[j·s − ½, (j+1)·s − ½) (SPEC 1, the convention of :class:`patriot.data.codecs.HeatmapCodec`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from patriot.data.codecs import HeatmapCodec

CIF_TARGET_CHANNELS = 4  # confidence, dx, dy, scale
CAF_TARGET_CHANNELS = 7  # confidence, dx1, dy1, dx2, dy2, scale1, scale2


@dataclass
class Fields:
    """Decoded field values (predicted or targets), numpy float arrays over (H, W) cells.

    cif_confidence (k, H, W) in [0, 1]; cif_vector (k, 2, H, W) cells to the keypoint;
    cif_spread (k, H, W) Laplace b in cells; cif_scale (k, H, W) cells.
    caf_confidence (e, H, W); caf_vector (e, 2, 2, H, W) [end a|b, (dx, dy)]; caf_spread
    (e, 2, H, W); caf_scale (e, 2, H, W).
    """

    cif_confidence: np.ndarray
    cif_vector: np.ndarray
    cif_spread: np.ndarray
    cif_scale: np.ndarray
    caf_confidence: np.ndarray
    caf_vector: np.ndarray
    caf_spread: np.ndarray
    caf_scale: np.ndarray


@dataclass(frozen=True)
class FieldCodec:
    """Keypoints of several instances in image pixels ↔ CIF/CAF targets at ``stride``.

    image_size: (width, height) px of the network input; skeleton: the CAF edges (a, b);
    radius: cells around a keypoint (CIF) or an edge (CAF) that point to it; sigmas: per-keypoint
    scale fractions of the instance size (√ box area), the keypoint file's OKS sigmas.
    """

    image_size: tuple[int, int]
    stride: int
    skeleton: tuple[tuple[int, int], ...]
    sigmas: tuple[float, ...]
    radius: float = 1.5

    @property
    def grid(self) -> HeatmapCodec:
        return HeatmapCodec(self.image_size, self.stride)

    @property
    def field_size(self) -> tuple[int, int]:
        """(width, height) in cells."""
        return self.grid.heatmap_size

    def _cells(self) -> np.ndarray:
        width, height = self.field_size
        ys, xs = np.mgrid[0:height, 0:width].astype(float)
        return np.stack([xs, ys], axis=-1)  # (H, W, 2)

    def _scales(self, keypoints: np.ndarray, visible: np.ndarray) -> np.ndarray:
        """(n, k) keypoint scales in cells: instance size × sigma, at least one cell."""
        sizes = np.ones(len(keypoints))
        for i, (xy, vis) in enumerate(zip(keypoints, visible, strict=True)):
            if vis.sum() >= 2:
                extent = xy[vis].max(axis=0) - xy[vis].min(axis=0)
                sizes[i] = np.sqrt(max(extent[0] * extent[1], extent.max() ** 2 * 0.1, 1.0))
        return np.maximum(sizes[:, None] * np.asarray(self.sigmas)[None, :] / self.stride, 1.0)

    def encode(self, keypoints: np.ndarray, visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """keypoints (n, k, 2) image px, visible (n, k) bool → (cif (k, 4, H, W), caf (e, 7, H, W))
        float32 targets: channel 0 is the 0/1 confidence, the others are valid where it is 1."""
        keypoints = np.asarray(keypoints, dtype=float).reshape(-1, len(self.sigmas), 2)
        visible = np.asarray(visible, dtype=bool).reshape(keypoints.shape[:2]) & np.isfinite(keypoints).all(
            -1
        )
        cells = self._cells()
        width, height = self.field_size
        k, e = keypoints.shape[1], len(self.skeleton)
        cif = np.zeros((k, CIF_TARGET_CHANNELS, height, width), np.float32)
        caf = np.zeros((e, CAF_TARGET_CHANNELS, height, width), np.float32)
        if len(keypoints) == 0:
            return cif, caf
        centres = self.grid.to_heatmap(keypoints)  # (n, k, 2) cells
        scales = self._scales(keypoints, visible)
        # CIF: per keypoint type, the nearest visible instance within the radius owns a cell
        for j in range(k):
            offsets = centres[:, j, None, None, :] - cells[None]  # (n, H, W, 2)
            distance = np.where(visible[:, j, None, None], np.linalg.norm(offsets, axis=-1), np.inf)
            owner = distance.argmin(axis=0)  # (H, W)
            inside = distance.min(axis=0) <= self.radius
            vector = centres[owner, j] - cells  # (H, W, 2)
            cif[j, 0] = inside
            cif[j, 1:3] = np.where(inside[None], np.moveaxis(vector, -1, 0), 0.0)
            cif[j, 3] = np.where(inside, scales[owner, j], 0.0)
        # CAF: distance of every cell to every instance's edge segment
        for edge, (a, b) in enumerate(self.skeleton):
            both = visible[:, a] & visible[:, b]
            if not both.any():
                continue
            start, end = centres[:, a], centres[:, b]  # (n, 2)
            direction = end - start
            length2 = np.maximum((direction**2).sum(-1), 1e-12)
            rel = cells[None] - start[:, None, None]  # (n, H, W, 2)
            along = np.clip((rel * direction[:, None, None]).sum(-1) / length2[:, None, None], 0.0, 1.0)
            foot = start[:, None, None] + along[..., None] * direction[:, None, None]
            seg_distance = np.where(both[:, None, None], np.linalg.norm(cells[None] - foot, axis=-1), np.inf)
            owner = seg_distance.argmin(axis=0)
            on_edge = seg_distance.min(axis=0) <= self.radius
            caf[edge, 0] = on_edge
            for channel, point in ((1, start), (3, end)):
                vec = point[owner] - cells  # (H, W, 2)
                caf[edge, channel : channel + 2] = np.where(on_edge[None], np.moveaxis(vec, -1, 0), 0.0)
            caf[edge, 5] = np.where(on_edge, scales[owner, a], 0.0)
            caf[edge, 6] = np.where(on_edge, scales[owner, b], 0.0)
        return cif, caf

    def target_fields(self, cif: np.ndarray, caf: np.ndarray, spread: float = 0.5) -> Fields:
        """Targets (as :meth:`encode` writes them) as :class:`Fields` with a constant ``spread``."""
        e = caf.shape[0]
        height, width = cif.shape[-2:]
        return Fields(
            cif_confidence=cif[:, 0],
            cif_vector=cif[:, 1:3],
            cif_spread=np.full(cif[:, 0].shape, spread),
            cif_scale=cif[:, 3],
            caf_confidence=caf[:, 0],
            caf_vector=caf[:, 1:5].reshape(e, 2, 2, height, width),
            caf_spread=np.full((e, 2, height, width), spread),
            caf_scale=caf[:, 5:7],
        )
