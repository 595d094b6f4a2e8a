"""The greedy CIF/CAF decoder in plain Python and numpy, a few numpy calls per keypoint: the
reference that :func:`patriot.data.fields_decoder.decode_instances` (numba kernels) must reproduce. This is
the code the package had before the kernels (src/patriot/data/fields.py before the kernels: the
splat, seeds, heap-ordered growth, refinement, occupancy map and keypoint NMS), unchanged but for
the name ``reference_decode_instances`` and ``options`` passed explicitly, so that the tests
compare against code that shares none of the compiled one's loops."""

from __future__ import annotations

import functools
import heapq

import cv2
import numpy as np

from patriot.data.fields import Fields
from patriot.data.fields_decoder import DecodeOptions


def accumulate_cif(fields: Fields, options: DecodeOptions) -> np.ndarray:
    """The CIF vectors splatted into a (k, H·f, W·f) confidence map (f = hr_factor), each vector
    adding its confidence at the point it regresses to, normalised so one keypoint seen by the
    ≈ π·r² cells around it reaches about 1, clipped to [0, 1]."""
    k, height, width = fields.cif_confidence.shape
    f = options.hr_factor
    hr = np.zeros((k, height * f, width * f), np.float32)
    kind, ys, xs = np.nonzero(fields.cif_confidence > options.vector_threshold)
    if len(kind):
        conf = fields.cif_confidence[kind, ys, xs]
        target = np.stack([xs, ys], -1) + fields.cif_vector[kind, :, ys, xs]
        hr_xy = (target + 0.5) * f - 0.5  # field cells → hr cells, same pixel-centre convention
        x0, y0 = np.floor(hr_xy[:, 0]).astype(int), np.floor(hr_xy[:, 1]).astype(int)
        fx, fy = hr_xy[:, 0] - x0, hr_xy[:, 1] - y0
        for dx, dy, w in (
            (0, 0, (1 - fx) * (1 - fy)),
            (1, 0, fx * (1 - fy)),
            (0, 1, (1 - fx) * fy),
            (1, 1, fx * fy),
        ):
            cx, cy = x0 + dx, y0 + dy
            ok = (cx >= 0) & (cy >= 0) & (cx < width * f) & (cy < height * f)
            np.add.at(hr, (kind[ok], cy[ok], cx[ok]), (conf * w)[ok])
    for i in range(k):
        hr[i] = cv2.GaussianBlur(hr[i], (0, 0), options.hr_blur * f, borderType=cv2.BORDER_CONSTANT)
    peak_per_keypoint = 1.0 / (2 * np.pi * (options.hr_blur * f) ** 2)  # the blur's peak of a unit mass
    return np.clip(hr / (peak_per_keypoint * np.pi * 1.5**2), 0.0, 1.0)


def _hr_value(hr: np.ndarray, kind: int, xy: np.ndarray, f: int) -> float:
    """The high-resolution map of keypoint ``kind`` at field cell ``xy`` (nearest hr cell, clamped
    to the map: a keypoint just past the border keeps the border's value)."""
    col, row = round((float(xy[0]) + 0.5) * f - 0.5), round((float(xy[1]) + 0.5) * f - 0.5)
    return float(hr[kind, min(max(row, 0), hr.shape[1] - 1), min(max(col, 0), hr.shape[2] - 1)])


def _refine(fields: Fields, kind: int, xy: np.ndarray, options: DecodeOptions) -> np.ndarray:
    """Mean of the CIF targets of ``kind`` within refine_radius of ``xy`` (weights conf/b), or xy."""
    height, width = fields.cif_confidence.shape[1:]
    r = int(np.ceil(options.refine_radius)) + 3
    x0, y0 = round(float(xy[0])), round(float(xy[1]))
    rows = slice(max(0, y0 - r), max(0, min(height, y0 + r + 1)))
    cols = slice(max(0, x0 - r), max(0, min(width, x0 + r + 1)))
    conf = fields.cif_confidence[kind, rows, cols]
    vector = fields.cif_vector[kind][:, rows, cols]
    tx = vector[0] + np.arange(cols.start, cols.stop)[None, :]
    ty = vector[1] + np.arange(rows.start, rows.stop)[:, None]
    near = (conf > options.vector_threshold) & (np.hypot(tx - xy[0], ty - xy[1]) <= options.refine_radius)
    if not near.any():
        return xy
    weight = conf[near] / np.maximum(fields.cif_spread[kind, rows, cols][near], 1e-3)
    return np.array([(tx[near] * weight).sum(), (ty[near] * weight).sum()]) / weight.sum()


@functools.lru_cache(maxsize=8)
def _neighbours(skeleton: tuple[tuple[int, int], ...]) -> dict[int, list[tuple[int, int, int]]]:
    """joint → [(edge, end of the edge the joint is at, the other joint)]."""
    out: dict[int, list[tuple[int, int, int]]] = {}
    for edge, (a, b) in enumerate(skeleton):
        out.setdefault(a, []).append((edge, 0, b))
        out.setdefault(b, []).append((edge, 1, a))
    return out


CafVectors = tuple[np.ndarray, np.ndarray, np.ndarray]  # ends (m, 2, 2), spreads (m, 2), confidences (m,)


def _grow(
    fields: Fields,
    skeleton: tuple[tuple[int, int], ...],
    caf_vectors: list[CafVectors],
    hr: np.ndarray,
    seed_kind: int,
    seed_xy: np.ndarray,
    seed_score: float,
    options: DecodeOptions,
) -> tuple[np.ndarray, np.ndarray]:
    """One instance from a seed: (k, 2) cells (NaN where not reached) and (k,) confidences. The
    frontier (a heap) extends from the most confident known keypoint first; along edge (a, b) the
    new keypoint is the far end of the CAF vector maximising ``c · exp(−d/b)``, d the distance of
    its near end to the known keypoint; its confidence √(that · the known keypoint's) × (½ + ½ ·
    the CIF map there)."""
    k = fields.cif_confidence.shape[0]
    xy = np.full((k, 2), np.nan)
    conf = np.zeros(k)
    xy[seed_kind], conf[seed_kind] = seed_xy, seed_score
    frontier: list[tuple[float, int, int, int]] = []

    def push(joint: int) -> None:
        for edge, end, target in _neighbours(skeleton)[joint]:
            if conf[target] == 0:
                heapq.heappush(frontier, (-conf[joint], edge, end, target))

    push(seed_kind)
    while frontier:
        _, edge, end, target = heapq.heappop(frontier)
        ends, spreads, caf_conf = caf_vectors[edge]
        if conf[target] > 0 or len(ends) == 0:
            continue
        source = skeleton[edge][end]
        distance = np.linalg.norm(ends[:, end] - xy[source], axis=1)
        kernel = caf_conf * np.exp(-distance / np.maximum(spreads[:, end], 1e-3))
        best = int(kernel.argmax())
        new_xy = _refine(fields, target, ends[best, 1 - end], options)
        # the connection's score × its source's, half-weighted by the CIF map where it lands (the
        # map is low for a keypoint just past the border, where few CIF cells see it)
        support = _hr_value(hr, target, new_xy, options.hr_factor)
        value = float(np.sqrt(kernel[best] * conf[source])) * (0.5 + 0.5 * support)
        if value < options.keypoint_threshold:
            continue
        xy[target], conf[target] = new_xy, value
        push(target)
    return xy, conf


def reference_decode_instances(
    fields: Fields, skeleton: tuple[tuple[int, int], ...], options: DecodeOptions
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fields → instances: keypoints (n, k, 2) in field cells, confidences (n, k) (0 = not found)
    and instance scores (n,) (mean keypoint confidence), best first."""
    k = fields.cif_confidence.shape[0]
    f = options.hr_factor
    hr = accumulate_cif(fields, options)
    # seeds: every confident CIF vector, scored by its confidence and the map where it points
    kind, ys, xs = np.nonzero(fields.cif_confidence > options.seed_threshold)
    targets = np.stack([xs, ys], -1) + fields.cif_vector[kind, :, ys, xs]
    hr_cells = np.round((targets + 0.5) * f - 0.5).astype(int)
    hr_at = hr[kind, np.clip(hr_cells[:, 1], 0, hr.shape[1] - 1), np.clip(hr_cells[:, 0], 0, hr.shape[2] - 1)]
    seed_scores = 0.5 * fields.cif_confidence[kind, ys, xs] + 0.5 * hr_at
    order = np.argsort(-seed_scores, kind="stable")
    # the best seed per (kind, hr cell): the vectors around one keypoint mostly point to one cell
    _, first = np.unique(np.column_stack([kind, hr_cells])[order], axis=0, return_index=True)
    order = order[np.sort(first)]
    # CAF vectors above threshold, per edge: (start, end, spread of start, confidence) per direction
    caf_vectors = []
    for edge in range(len(skeleton)):
        ey, ex = np.nonzero(fields.caf_confidence[edge] > options.vector_threshold)
        cell = np.stack([ex, ey], -1).astype(float)
        ends = cell[:, None] + np.moveaxis(fields.caf_vector[edge][:, :, ey, ex], -1, 0)  # (m, 2, 2)
        caf_vectors.append((ends, fields.caf_spread[edge][:, ey, ex].T, fields.caf_confidence[edge, ey, ex]))
    instances: list[tuple[np.ndarray, np.ndarray]] = []
    occupancy = Occupancy(fields.cif_confidence.shape, options.seed_radius)
    for index in order:
        if len(instances) >= options.max_instances:
            break
        j, seed_xy, score = int(kind[index]), targets[index], float(seed_scores[index])
        if occupancy.taken(j, seed_xy):
            continue
        xy, conf = _grow(
            fields, skeleton, caf_vectors, hr, j, _refine(fields, j, seed_xy, options), score, options
        )
        found = conf > 0
        if conf[found].mean() < options.instance_threshold:
            occupancy.take(j, seed_xy)  # the seed's duplicates would fail the same way
            continue
        instances.append((xy, conf))
        for joint in np.nonzero(found)[0]:
            occupancy.take(joint, xy[joint])
    return _keypoint_nms(instances, k, options)


class Occupancy:
    """Per keypoint type, the field cells within ``radius`` of a decoded keypoint (the paper's
    occupancy map): O(1) to ask whether a seed lies next to one already taken."""

    def __init__(self, shape: tuple[int, int, int], radius: float):
        self.grid = np.zeros(shape, bool)
        r = int(np.ceil(radius))
        dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
        disk = np.hypot(dx, dy) < radius  # around the nearest cell (a ≤ ½-cell approximation)
        self.dx, self.dy = dx[disk], dy[disk]

    def take(self, kind: int, xy: np.ndarray) -> None:
        height, width = self.grid.shape[1:]
        cols = np.clip(round(float(xy[0])) + self.dx, 0, width - 1)
        rows = np.clip(round(float(xy[1])) + self.dy, 0, height - 1)
        self.grid[kind, rows, cols] = True

    def taken(self, kind: int, xy: np.ndarray) -> bool:
        col, row = round(float(xy[0])), round(float(xy[1]))
        height, width = self.grid.shape[1:]
        return bool(self.grid[kind, min(max(row, 0), height - 1), min(max(col, 0), width - 1)])


def _keypoint_nms(
    instances: list[tuple[np.ndarray, np.ndarray]], k: int, options: DecodeOptions
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Keypoint non-maximum suppression (the paper's): best instance first, a keypoint within
    seed_radius of a kept instance's keypoint of the same type is dropped; instances left empty
    or below instance_threshold go. A seed that its own instance could not reach (e.g. a keypoint
    the map lost at the border) would otherwise regrow a copy of that instance."""
    if not instances:
        return np.zeros((0, k, 2)), np.zeros((0, k)), np.zeros(0)
    keypoints = np.stack([i[0] for i in instances])
    confidence = np.stack([i[1] for i in instances])
    order = np.argsort(-np.array([c[c > 0].mean() for c in confidence]), kind="stable")
    keypoints, confidence = keypoints[order], confidence[order]
    for i in range(1, len(keypoints)):
        found = confidence[:i] > 0  # (i, k) kept so far
        distance = np.linalg.norm(np.nan_to_num(keypoints[:i] - keypoints[i][None], nan=np.inf), axis=-1)
        suppressed = (found & (distance < options.seed_radius)).any(axis=0)
        confidence[i, suppressed] = 0.0
        keypoints[i, suppressed] = np.nan
    mean = np.array([c[c > 0].mean() if (c > 0).any() else 0.0 for c in confidence])
    keep = mean >= max(options.instance_threshold, 1e-12)
    keypoints, confidence, scores = keypoints[keep], confidence[keep], mean[keep]
    order = np.argsort(-scores, kind="stable")
    return keypoints[order], confidence[order], scores[order]
