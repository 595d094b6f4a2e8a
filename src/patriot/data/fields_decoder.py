"""The greedy CIF/CAF decoder of the ``pifpaf`` pipeline (the fields and their encoding:
:mod:`patriot.data.fields`), written from the paper (Kreiss et al., *OpenPifPaf*, 2021).

Decoding (:func:`decode_instances`): the CIF vectors are accumulated into a high-resolution confidence map
(a bilinear splat, then an OpenCV Gaussian blur — a fixed kernel instead of the paper's per-vector
Gaussian of the predicted scale), seeds are CIF vectors rescored by that map, and each seed grows
an instance greedily along the CAF edges, from the most confident known keypoint first (a heap;
the paper orders by connection score); a new keypoint is the CAF end of the best vector whose other
end is nearest the known keypoint (Laplace kernel ``exp(−d/b)``), refined by the CIF vectors
pointing near it. The per-seed and per-keypoint loops are numba kernels (:func:`decode_instances`
says why, and what the first call costs).

Units: field cells, as in :mod:`patriot.data.fields`.
"""

from __future__ import annotations

import functools
import heapq
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numba
import numpy as np

from patriot.data.fields import FieldCodec, Fields


@dataclass(frozen=True)
class DecodeOptions:
    """Thresholds of the greedy decoder. hr_factor: high-resolution map cells per field cell."""

    seed_threshold: float = 0.3
    vector_threshold: float = 0.2
    keypoint_threshold: float = 0.15
    instance_threshold: float = 0.2
    hr_factor: int = 2
    hr_blur: float = 1.0
    seed_radius: float = 2.0
    refine_radius: float = 1.0
    max_instances: int = 50


def accumulate_cif(
    fields: Fields, options: DecodeOptions = DecodeOptions(), *, saturate: bool = True
) -> np.ndarray:
    """The CIF vectors splatted into a (k, H·f, W·f) confidence map (f = hr_factor), each vector
    adding its confidence at the point it regresses to, normalised so one keypoint seen by the
    ≈ π·r² cells around it reaches about 1, clipped to [0, 1] (``saturate=False``: not clipped, so
    that a network whose confidence fires over more cells than that still has a peak to find)."""
    k, height, width = fields.cif_confidence.shape
    f = options.hr_factor
    hr = np.zeros((k, height * f, width * f), np.float32)
    kind, ys, xs = np.nonzero(fields.cif_confidence > options.vector_threshold)
    target = np.stack([xs, ys], -1) + fields.cif_vector[kind, :, ys, xs]
    hr_xy = (target + 0.5) * f - 0.5  # field cells → hr cells, same pixel-centre convention
    _splat(hr, kind, np.ascontiguousarray(hr_xy, dtype=float), fields.cif_confidence[kind, ys, xs])
    for i in range(k):
        hr[i] = cv2.GaussianBlur(hr[i], (0, 0), options.hr_blur * f, borderType=cv2.BORDER_CONSTANT)
    peak_per_keypoint = 1.0 / (2 * np.pi * (options.hr_blur * f) ** 2)  # the blur's peak of a unit mass
    hr /= peak_per_keypoint * np.pi * 1.5**2
    return np.clip(hr, 0.0, 1.0) if saturate else hr


@numba.njit(cache=True)
def _splat(hr: np.ndarray, kind: np.ndarray, hr_xy: np.ndarray, confidence: np.ndarray) -> None:
    """Add each confidence (n,) bilinearly around its point hr_xy (n, 2) into map kind (n,) of hr
    (k, H, W), in place; corner after corner, then vector after vector (the order of four
    ``np.add.at`` calls, so that the float32 sums round alike)."""
    height, width = hr.shape[1:]
    for corner in range(4):
        dx, dy = corner % 2, corner // 2
        for i in range(len(kind)):
            x0, y0 = np.floor(hr_xy[i, 0]), np.floor(hr_xy[i, 1])
            fx, fy = hr_xy[i, 0] - x0, hr_xy[i, 1] - y0
            col, row = int(x0) + dx, int(y0) + dy
            if 0 <= col < width and 0 <= row < height:
                hr[kind[i], row, col] += confidence[i] * ((fx if dx else 1 - fx) * (fy if dy else 1 - fy))


class _Cif(NamedTuple):
    """One class's CIF as the kernels read it: confidence (k, H, W), vector (k, 2, H, W) cells,
    spread (k, H, W) cells; contiguous, in the fields' own dtypes."""

    confidence: np.ndarray
    vector: np.ndarray
    spread: np.ndarray


class _Caf(NamedTuple):
    """The CAF vectors above vector_threshold, edge after edge: edge e's are rows start[e] to
    start[e + 1] of ends (m, 2, 2) cells [end a|b, (x, y)], spreads (m, 2) cells, confidence (m,).
    For the search, by end: order (2, m), each edge's rows by the x of that end, and those x
    (2, m); the largest confidence and spread (floored at 1e-3) of all the vectors."""

    ends: np.ndarray
    spreads: np.ndarray
    confidence: np.ndarray
    start: np.ndarray
    order: np.ndarray
    sorted_x: np.ndarray
    confidence_max: float
    spread_max: float


class _Skeleton(NamedTuple):
    """edges (e, 2) joints (a, b); for joint j, rows start[j] to start[j + 1] of edge, end (the end
    of the edge j is at: 0 = a, 1 = b) and other (the edge's other joint), in edge order."""

    edges: np.ndarray
    start: np.ndarray
    edge: np.ndarray
    end: np.ndarray
    other: np.ndarray


class _Limits(NamedTuple):
    """DecodeOptions as kernel arguments. vector_threshold and spread_floor (1e-3) are in the dtypes
    of the CIF confidence and spread, caf_spread_floor (1e-3) in the CAF spread's, so that the
    comparisons and quotients round as numpy's do on those arrays."""

    vector_threshold: float
    spread_floor: float
    caf_spread_floor: float
    keypoint_threshold: float
    instance_threshold: float
    refine_radius: float
    hr_factor: int


@functools.lru_cache(maxsize=8)
def _skeleton_table(skeleton: tuple[tuple[int, int], ...], k: int) -> _Skeleton:
    """The skeleton of ``k`` joints as arrays (cached: one per keypoint set)."""
    rows: list[list[tuple[int, int, int]]] = [[] for _ in range(k)]
    for edge, (a, b) in enumerate(skeleton):
        rows[a].append((edge, 0, b))
        rows[b].append((edge, 1, a))
    flat = np.array([row for joint in rows for row in joint], np.int64).reshape(-1, 3)
    start = np.cumsum([0] + [len(joint) for joint in rows]).astype(np.int64)
    edges = np.array(skeleton, np.int64).reshape(-1, 2)
    return _Skeleton(edges, start, *(np.ascontiguousarray(column) for column in flat.T))


@numba.njit(cache=True)
def _pairwise_sum(values: np.ndarray) -> float:
    """Sum of a 1-D array in its dtype, in numpy's order (pairwise blocks of 128, 8 accumulators)."""
    n = len(values)
    if n < 8:
        total = values.dtype.type(0)
        for i in range(n):
            total += values[i]
        return total
    if n <= 128:
        r = values[:8].copy()
        i = 8
        while i < n - n % 8:
            for j in range(8):
                r[j] += values[i + j]
            i += 8
        total = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
        while i < n:
            total += values[i]
            i += 1
        return total
    half = n // 2
    half -= half % 8
    return _pairwise_sum(values[:half]) + _pairwise_sum(values[half:])


@numba.njit(cache=True)
def _hr_value(hr: np.ndarray, kind: int, x: float, y: float, f: int) -> float:
    """The high-resolution map of keypoint ``kind`` at field cell (x, y) (nearest hr cell, clamped
    to the map: a keypoint just past the border keeps the border's value)."""
    col, row = round((x + 0.5) * f - 0.5), round((y + 0.5) * f - 0.5)
    return float(hr[kind, min(max(row, 0), hr.shape[1] - 1), min(max(col, 0), hr.shape[2] - 1)])


@numba.njit(cache=True)
def _refine(cif: _Cif, kind: int, x: float, y: float, limits: _Limits) -> tuple[float, float]:
    """Mean of the CIF targets of ``kind`` within refine_radius of (x, y) (weights conf/b), or (x, y)."""
    height, width = cif.confidence.shape[1:]
    r = int(np.ceil(limits.refine_radius)) + 3
    x0, y0 = round(x), round(y)
    rows = range(max(0, y0 - r), max(0, min(height, y0 + r + 1)))
    cols = range(max(0, x0 - r), max(0, min(width, x0 + r + 1)))
    conf = np.empty(len(rows) * len(cols), cif.confidence.dtype)
    spread = np.empty(len(conf), cif.spread.dtype)
    target = np.empty((2, len(conf)))
    n = 0
    for row in rows:
        for col in cols:
            tx, ty = cif.vector[kind, 0, row, col] + col, cif.vector[kind, 1, row, col] + row
            c = cif.confidence[kind, row, col]
            if c > limits.vector_threshold and np.hypot(tx - x, ty - y) <= limits.refine_radius:
                conf[n], spread[n], target[0, n], target[1, n] = c, cif.spread[kind, row, col], tx, ty
                n += 1
    if n == 0:
        return x, y
    weight = conf[:n] / np.maximum(spread[:n], limits.spread_floor)
    total = _pairwise_sum(weight)
    return _pairwise_sum(target[0, :n] * weight) / total, _pairwise_sum(target[1, :n] * weight) / total


@numba.njit(cache=True)
def _best_connection(
    caf: _Caf, edge: int, end: int, x: float, y: float, limits: _Limits
) -> tuple[int, float]:
    """The row of edge's CAF vectors maximising ``c · exp(−d/b)`` (d: the distance of its ``end``
    to (x, y); the first row of equal ones) and that maximum. Rows are visited by their x distance
    to x, and the visit stops where no row can reach the best so far: beyond gap
    b_max · (ln(c_max / best) + 1e-9) every kernel is below best · (1 − 1e-9), far above the
    rounding, so the answer is the exhaustive argmax's while the cost no longer grows with every
    aircraft in the frame."""
    first, last = caf.start[edge], caf.start[edge + 1]
    order, sorted_x = caf.order[end], caf.sorted_x[end]
    right = first + np.searchsorted(sorted_x[first:last], x)
    left = right - 1
    best, best_kernel, reach = -1, -np.inf, np.inf
    while left >= first or right < last:
        if right < last and (left < first or sorted_x[right] - x <= x - sorted_x[left]):
            gap, m = sorted_x[right] - x, order[right]
            right += 1
        else:
            gap, m = x - sorted_x[left], order[left]
            left -= 1
        if gap > reach:
            break
        dx, dy = caf.ends[m, end, 0] - x, caf.ends[m, end, 1] - y
        spread = max(caf.spreads[m, end], limits.caf_spread_floor)
        kernel = caf.confidence[m] * np.exp(-np.sqrt(dx * dx + dy * dy) / spread)
        if kernel > best_kernel or (kernel == best_kernel and m < best):
            best, best_kernel = m, kernel
            if kernel > 0:
                reach = caf.spread_max * (np.log(caf.confidence_max / kernel) + 1e-9)
    return best, best_kernel


@numba.njit(cache=True)
def _grow(
    cif: _Cif,
    caf: _Caf,
    skeleton: _Skeleton,
    hr: np.ndarray,
    seed_kind: int,
    seed_x: float,
    seed_y: float,
    seed_score: float,
    limits: _Limits,
) -> tuple[np.ndarray, np.ndarray]:
    """One instance from a seed: (k, 2) cells (NaN where not reached) and (k,) confidences. The
    frontier (a heap) extends from the most confident known keypoint first; along edge (a, b) the
    new keypoint is the far end of the CAF vector maximising ``c · exp(−d/b)``, d the distance of
    its near end to the known keypoint; its confidence √(that · the known keypoint's) × (½ + ½ ·
    the CIF map there)."""
    k = cif.confidence.shape[0]
    xy = np.full((k, 2), np.nan)
    conf = np.zeros(k)
    xy[seed_kind, 0], xy[seed_kind, 1], conf[seed_kind] = seed_x, seed_y, seed_score
    frontier = [(0.0, 0, 0, 0)]  # (−confidence of the known joint, edge, its end there, joint to find)
    frontier.pop()
    joint = seed_kind  # the keypoint just found, whose edges join the frontier
    while joint >= 0:
        for row in range(skeleton.start[joint], skeleton.start[joint + 1]):
            if conf[skeleton.other[row]] == 0:
                item = (-conf[joint], skeleton.edge[row], skeleton.end[row], skeleton.other[row])
                heapq.heappush(frontier, item)
        joint = -1
        while frontier and joint < 0:
            _, edge, end, target = heapq.heappop(frontier)
            first, last = caf.start[edge], caf.start[edge + 1]
            if conf[target] > 0 or first == last:
                continue
            source = skeleton.edges[edge, end]
            best, best_kernel = _best_connection(caf, edge, end, xy[source, 0], xy[source, 1], limits)
            new_x, new_y = _refine(
                cif, target, caf.ends[best, 1 - end, 0], caf.ends[best, 1 - end, 1], limits
            )
            # the connection's score × its source's, half-weighted by the CIF map where it lands
            # (the map is low for a keypoint just past the border, where few CIF cells see it)
            support = _hr_value(hr, target, new_x, new_y, limits.hr_factor)
            value = np.sqrt(best_kernel * conf[source]) * (0.5 + 0.5 * support)
            if value >= limits.keypoint_threshold:
                xy[target, 0], xy[target, 1], conf[target] = new_x, new_y, value
                joint = target
    return xy, conf


@numba.njit(cache=True)
def _take(occupied: np.ndarray, kind: int, x: float, y: float, dx: np.ndarray, dy: np.ndarray) -> None:
    """Mark the cells (dx, dy) around the cell nearest (x, y), clipped to the grid, as taken."""
    height, width = occupied.shape[1:]
    col, row = round(x), round(y)
    for i in range(len(dx)):
        occupied[kind, min(max(row + dy[i], 0), height - 1), min(max(col + dx[i], 0), width - 1)] = True


@numba.njit(cache=True)
def _taken(occupied: np.ndarray, kind: int, x: float, y: float) -> bool:
    """Whether the cell nearest (x, y) (clamped to the grid) is taken."""
    height, width = occupied.shape[1:]
    return occupied[kind, min(max(round(y), 0), height - 1), min(max(round(x), 0), width - 1)]


@numba.njit(cache=True)
def _grow_seeds(
    seed_kind: np.ndarray,
    seed_xy: np.ndarray,
    seed_score: np.ndarray,
    cif: _Cif,
    caf: _Caf,
    skeleton: _Skeleton,
    hr: np.ndarray,
    limits: _Limits,
    disk_dx: np.ndarray,
    disk_dy: np.ndarray,
    max_instances: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Seeds (n,), (n, 2) cells, (n,), best first → instances: keypoints (m, k, 2) cells and
    confidences (m, k). The paper's occupancy map: per keypoint type, the cells within seed_radius
    (the disk dx, dy) of a decoded keypoint; a seed on a taken cell is skipped, one whose instance
    fails instance_threshold takes its own cell (its duplicates would fail the same way)."""
    k = cif.confidence.shape[0]
    occupied = np.zeros(cif.confidence.shape, np.bool_)
    keypoints = np.empty((max_instances, k, 2))
    confidence = np.empty((max_instances, k))
    n = 0
    for i in range(len(seed_kind)):
        if n >= max_instances:
            break
        j, x, y = seed_kind[i], seed_xy[i, 0], seed_xy[i, 1]
        if _taken(occupied, j, x, y):
            continue
        refined_x, refined_y = _refine(cif, j, x, y, limits)
        xy, conf = _grow(cif, caf, skeleton, hr, j, refined_x, refined_y, seed_score[i], limits)
        found = np.nonzero(conf > 0)[0]
        if _pairwise_sum(conf[found]) / len(found) < limits.instance_threshold:
            _take(occupied, j, x, y, disk_dx, disk_dy)
            continue
        keypoints[n], confidence[n] = xy, conf
        n += 1
        for joint in found:
            _take(occupied, joint, xy[joint, 0], xy[joint, 1], disk_dx, disk_dy)
    return keypoints[:n], confidence[:n]


def _occupancy_disk(radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Offsets (dx, dy) of the cells within ``radius`` of a cell: the occupancy stamp around the
    cell nearest a keypoint (a ≤ ½-cell approximation of the disk around the keypoint)."""
    r = int(np.ceil(radius))
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    disk = np.hypot(dx, dy) < radius
    return dx[disk].astype(np.int64), dy[disk].astype(np.int64)


@numba.njit(cache=True)
def _sort_by_x(ends: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per end, each edge's rows (start[e] to start[e + 1] of ends (m, 2, 2)) ordered by that end's
    x: the rows (2, m) and the x (2, m). Equal x may come in any order (the search breaks ties)."""
    order = np.empty((2, len(ends)), np.int64)
    sorted_x = np.empty((2, len(ends)))
    for end in range(2):
        for edge in range(len(start) - 1):
            first, last = start[edge], start[edge + 1]
            rows = first + np.argsort(ends[first:last, end, 0])
            order[end, first:last] = rows
            sorted_x[end, first:last] = ends[rows, end, 0]
    return order, sorted_x


def _caf_vectors(fields: Fields, edges: int, threshold: float) -> _Caf:
    """The CAF vectors above ``threshold``, every edge's in one table."""
    edge, ys, xs = np.nonzero(fields.caf_confidence[:edges] > threshold)
    cells = np.stack([xs, ys], -1).astype(float)
    ends = cells[:, None] + fields.caf_vector[edge, :, :, ys, xs]  # (m, 2, 2)
    spreads = np.ascontiguousarray(fields.caf_spread[edge, :, ys, xs])
    confidence = fields.caf_confidence[edge, ys, xs]
    start = np.searchsorted(edge, np.arange(edges + 1)).astype(np.int64)
    order, sorted_x = _sort_by_x(ends, start)
    floor = spreads.dtype.type(1e-3)
    return _Caf(
        ends=ends,
        spreads=spreads,
        confidence=confidence,
        start=start,
        order=order,
        sorted_x=sorted_x,
        confidence_max=float(confidence.max(initial=0.0)),
        spread_max=float(max(spreads.max(initial=floor), floor)),
    )


def decode_instances(
    fields: Fields, skeleton: tuple[tuple[int, int], ...], options: DecodeOptions = DecodeOptions()
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fields → instances: keypoints (n, k, 2) in field cells, confidences (n, k) (0 = not found)
    and instance scores (n,) (mean keypoint confidence), best first.

    Vectorised numpy prepares the arrays (CIF map, seeds, CAF table); the loops are small numba
    kernels on them. Why numba: on the exact targets of 40 F/A-18s in pano_2's view (640×352,
    benchmarks/bottomup.py) a frame has 4200 confident CIF vectors, 630 seeds after
    deduplication, 47 of them grown into 46 instances, ≈ 720 keypoint searches, each a few numpy
    calls on arrays of 10-500 elements. The plain-Python decoder (the tests'
    reference, tests/data/fields_reference.py) took 0.056 s a frame; cProfile put 32 % of it in
    the CIF refinement (740 calls), 18 % in the occupancy stamps (720), 17 % in the growth loop's
    own lines and most of the rest in numpy's per-call overhead (norm, clip, small reductions);
    the vectorised steps were ≈ 8 %. And the CAF search scanned every vector of an edge in the
    frame, so a keypoint cost more with every aircraft added. Compiled, with the search limited to
    the vectors that can win (:func:`_best_connection`), the whole decode takes ≈ 5 ms at 40
    aircraft and ≈ 2 ms at 2. The kernels keep numpy's arithmetic (thresholds in the fields'
    dtypes, numpy's pairwise sums, the same tie-breaks): tests/data/test_fields_decoder.py checks
    they return the Python decoder's instances within 1e-9 cells.

    First call: ``cache=True`` keeps the machine code in ``__pycache__`` beside this file, so only
    the first call after an install or an edit of this file compiles: ≈ 11 s for the first field
    dtypes, ≈ 4 s more for the other (network fields are all float32, :meth:`FieldCodec.target_fields`
    has float64 spreads), at load ≈ 3.5 on this 2-core machine; a new process then loads the
    cached code in ≈ 0.4 s on its first call.
    """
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
    cell = hr_cells - hr_cells.min(axis=0, initial=0)
    columns, rows = cell.max(axis=0, initial=0) + 1
    _, first = np.unique(((kind * rows + cell[:, 1]) * columns + cell[:, 0])[order], return_index=True)
    order = order[np.sort(first)]
    cif = _Cif(
        *(np.ascontiguousarray(a) for a in (fields.cif_confidence, fields.cif_vector, fields.cif_spread))
    )
    caf = _caf_vectors(fields, len(skeleton), options.vector_threshold)
    limits = _Limits(
        vector_threshold=cif.confidence.dtype.type(options.vector_threshold),
        spread_floor=cif.spread.dtype.type(1e-3),
        caf_spread_floor=caf.spreads.dtype.type(1e-3),
        keypoint_threshold=float(options.keypoint_threshold),
        instance_threshold=float(options.instance_threshold),
        refine_radius=float(options.refine_radius),
        hr_factor=int(f),
    )
    keypoints, confidence = _grow_seeds(
        kind[order].astype(np.int64),
        np.ascontiguousarray(targets[order], dtype=float),
        seed_scores[order].astype(float),
        cif,
        caf,
        _skeleton_table(tuple(map(tuple, skeleton)), k),
        hr,
        limits,
        *_occupancy_disk(options.seed_radius),
        int(options.max_instances),
    )
    return _keypoint_nms(keypoints, confidence, options)


def _keypoint_nms(
    keypoints: np.ndarray, confidence: np.ndarray, options: DecodeOptions
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Keypoint non-maximum suppression (the paper's) on instances (n, k, 2), (n, k): best instance
    first, a keypoint within seed_radius of a kept instance's keypoint of the same type is dropped;
    instances left empty or below instance_threshold go. A seed that its own instance could not
    reach (e.g. a keypoint the map lost at the border) would otherwise regrow a copy of that instance."""
    order = np.argsort(-_found_means(confidence), kind="stable")
    keypoints, confidence = keypoints[order], confidence[order]
    _suppress(keypoints, confidence, float(options.seed_radius))
    mean = _found_means(confidence)
    keep = mean >= max(options.instance_threshold, 1e-12)
    keypoints, confidence, scores = keypoints[keep], confidence[keep], mean[keep]
    order = np.argsort(-scores, kind="stable")
    return keypoints[order], confidence[order], scores[order]


@numba.njit(cache=True)
def _found_means(confidence: np.ndarray) -> np.ndarray:
    """(n, k) → (n,) the mean of each row's found (> 0) confidences, 0 where none is."""
    means = np.zeros(len(confidence))
    for i in range(len(confidence)):
        found = confidence[i][confidence[i] > 0]
        if len(found):
            means[i] = _pairwise_sum(found) / len(found)
    return means


@numba.njit(cache=True)
def _suppress(keypoints: np.ndarray, confidence: np.ndarray, radius: float) -> None:
    """In place, instances in order: drop (NaN, 0) each keypoint within ``radius`` of a found
    keypoint of the same type in an earlier instance."""
    n, k = confidence.shape
    for i in range(1, n):
        for j in range(k):
            for earlier in range(i):
                dx = keypoints[earlier, j, 0] - keypoints[i, j, 0]
                dy = keypoints[earlier, j, 1] - keypoints[i, j, 1]
                if confidence[earlier, j] > 0 and np.sqrt(dx * dx + dy * dy) < radius:
                    confidence[i, j] = 0.0
                    keypoints[i, j] = np.nan
                    break


def decode_to_pixels(
    fields: Fields, codec: FieldCodec, options: DecodeOptions = DecodeOptions()
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`decode_instances` with the keypoints in image pixels (not-found keypoints are NaN)."""
    cells, confidence, scores = decode_instances(fields, codec.skeleton, options)
    return codec.grid.from_heatmap(cells), confidence, scores
