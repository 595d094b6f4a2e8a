"""Grouping keypoints into aircraft by the deck's geometry instead of the network's association.

A bottom-up network finds keypoints (pifpaf's CIF, HigherHRNet's heatmaps) sooner than it learns
which of them belong together (pifpaf's CAF, HigherHRNet's tags): after one CPU epoch on the
top-down hrnet's backbone the nearest decoded keypoint of the right type is ≈ 6 px from the truth,
yet hardly any decoded instance is one aircraft (references/README.md, "pifpaf on the top-down
hrnet"). But here every aircraft is the same rigid, known model standing level on a known deck
seen by a calibrated camera: a pose has three unknowns, and two keypoints of one aircraft fix
them. So this module pools a camera's decoded keypoints of one class, whatever instance they were
decoded in, and groups them as the deck solver seeds a pose (:func:`patriot.geometry.deck_pose.seed_deck_pose`):

1. every candidate's pixel ray meets the plane at its keypoint type's model height: a deck point;
2. a pair of candidates of two types, near each other in the image, is a pose hypothesis (a 2D
   rigid motion of the model) when the two deck points are as far apart as the model's keypoints
   (within ``pair_tolerance_m``): pairs from two aircraft rarely are;
3. each hypothesis projects the model; per type the nearest candidate within ``inlier_px`` supports
   it (its confidence × the MSAC weight 1 − e²/τ²);
4. greedily, the best-supported hypothesis becomes a keypoint set (those nearest candidates), every
   candidate supporting it is removed (so the duplicates of its keypoints that other decoded
   instances hold make no second aircraft), and the rest are rescored, until no hypothesis keeps
   ``min_keypoints`` types.

Both wing models are tried (the folded wingtips are elsewhere). The sets then go through the
pipeline's solver like any other (:func:`patriot.pipelines.solving.solve_keypoint_sets`), which
also removes the duplicates of one aircraft found under two classes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from patriot.geometry.camera import Camera, intersect_rays_with_plane, pixel_rays, project_points
from patriot.geometry.deck_pose import rigid_motions_from_pairs
from patriot.geometry.pose import planar_poses_to_deck

WING_MODELS = ("spread", "folded")
GROUPINGS = ("network", "deck")  # who says which keypoints make an aircraft: the decoder, or this module


@dataclass(frozen=True)
class GroupingOptions:
    """pair_tolerance_m: how much two candidates' deck points may differ in distance from their model
    keypoints' (m); min_baseline_m: model keypoints closer than this give no usable heading;
    inlier_px: a candidate within this of its type's projected keypoint supports a pose;
    min_keypoints: fewer supporting types make no aircraft; min_support: nor does a weaker sum
    of support (each type adds up to its confidence: 17 sure keypoints make 17); max_instances:
    a cap a camera; pair_neighbours: each candidate makes hypotheses with its nearest this many
    in the image."""

    pair_tolerance_m: float = 1.5
    min_baseline_m: float = 1.0
    inlier_px: float = 10.0
    min_keypoints: int = 5
    min_support: float = 8.0
    max_instances: int = 60
    pair_neighbours: int = 24


@dataclass
class Candidates:
    """One camera's keypoints of one class, however decoded: types (m,) keypoint indices,
    pixels (m, 2) image px, confidence (m,) in (0, 1]."""

    types: np.ndarray
    pixels: np.ndarray
    confidence: np.ndarray

    def __len__(self) -> int:
        return len(self.types)


@dataclass
class GroupedSet:
    """One aircraft's keypoints: xy (k, 2) image px (0 where not found), confidence (k,) (0 = not
    found), the hypothesis' support (the sum of its MSAC weights) and its (x m, y m, yaw rad)."""

    xy: np.ndarray
    confidence: np.ndarray
    support: float
    pose: tuple[float, float, float]


def candidates_from_instances(xy: np.ndarray, confidence: np.ndarray) -> Candidates:
    """Decoded instances' keypoints (n, k, 2) image px and confidences (n, k) (0 = missing) → the
    pool of their found keypoints."""
    xy = np.asarray(xy, dtype=float).reshape(-1, np.shape(confidence)[-1], 2)
    confidence = np.asarray(confidence, dtype=float).reshape(xy.shape[:2])
    found = (confidence > 0) & np.isfinite(xy).all(axis=-1)
    rows, types = np.nonzero(found)
    return Candidates(types.astype(int), xy[rows, types], confidence[rows, types])


def _deck_points(camera: Camera, candidates: Candidates, model: np.ndarray) -> np.ndarray:
    """(m, 2) deck (x, y) where each candidate's ray meets its type's model height (NaN: never)."""
    origin, directions = pixel_rays(camera, candidates.pixels)
    return intersect_rays_with_plane(origin, directions, model[candidates.types, 2])[:, :2]


def _neighbour_pairs(pixels: np.ndarray, neighbours: int) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (a < b) of each of the (m, 2) pixels with its ``neighbours`` nearest in the
    image (scipy's cKDTree): one aircraft's keypoints lie near each other, so the pairs, and the
    hypotheses, grow linearly with the keypoints in view rather than with their square."""
    m = len(pixels)
    if m < 2:
        return np.zeros(0, int), np.zeros(0, int)
    _, nearest = cKDTree(pixels).query(pixels, k=min(neighbours + 1, m))
    a = np.repeat(np.arange(m), nearest.shape[1] - 1)
    b = nearest[:, 1:].reshape(-1)
    pairs = np.unique(np.sort(np.column_stack([a, b]), axis=1), axis=0)
    return pairs[:, 0], pairs[:, 1]


def _hypotheses(
    candidates: Candidates, deck: np.ndarray, model: np.ndarray, options: GroupingOptions
) -> tuple[np.ndarray, np.ndarray]:
    """Pose hypotheses (H, 3) (x, y, yaw rad) from the candidate pairs that fit the model, and
    those pairs (H, 2) candidate indices."""
    a, b = _neighbour_pairs(candidates.pixels, options.pair_neighbours)
    ta, tb = candidates.types[a], candidates.types[b]
    source = model[tb, :2] - model[ta, :2]
    target = deck[b] - deck[a]
    model_distance = np.linalg.norm(source, axis=1)
    with np.errstate(invalid="ignore"):
        fits = np.abs(np.linalg.norm(target, axis=1) - model_distance) <= options.pair_tolerance_m
    keep = (ta != tb) & (model_distance >= options.min_baseline_m) & fits
    a, b = a[keep], b[keep]
    poses = rigid_motions_from_pairs(model[ta[keep], :2], model[tb[keep], :2], deck[a], deck[b])
    return poses, np.column_stack([a, b])


def _weights(
    camera: Camera, candidates: Candidates, model: np.ndarray, poses: np.ndarray, options: GroupingOptions
) -> np.ndarray:
    """(H, m) how much each candidate supports each of (H, 3) poses: its confidence × the MSAC
    weight 1 − e²/τ² of its distance e to its type's projected keypoint (0 beyond τ = inlier_px)."""
    k, h = len(model), len(poses)
    projected, depth = project_points(camera, planar_poses_to_deck(model, poses).reshape(-1, 3))
    projected = projected.reshape(h, k, 2)
    ahead = (depth.reshape(h, k) > 0)[:, candidates.types]  # (H, m)
    errors = np.linalg.norm(projected[:, candidates.types] - candidates.pixels[None], axis=-1)  # (H, m)
    with np.errstate(invalid="ignore"):
        msac = np.where(ahead & np.isfinite(errors), 1.0 - (errors / options.inlier_px) ** 2, 0.0)
    return msac.clip(0.0) * candidates.confidence


def _best_per_type(weights: np.ndarray, types: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Each hypothesis' supporting candidate per type (H, k) (−1: none) and its weight (H, k)."""
    h = len(weights)
    best, value = np.full((h, k), -1), np.zeros((h, k))
    for j in range(k):
        of_type = np.flatnonzero(types == j)
        if len(of_type) == 0:
            continue
        pick = weights[:, of_type].argmax(axis=1)
        value[:, j] = weights[np.arange(h), of_type[pick]]
        best[:, j] = np.where(value[:, j] > 0, of_type[pick], -1)
    return best, value


def group_on_deck(
    camera: Camera,
    candidates: Candidates,
    models: dict[str, np.ndarray],
    options: GroupingOptions = GroupingOptions(),
) -> list[GroupedSet]:
    """One camera's candidates of one class → keypoint sets, one per aircraft found, best first.
    ``models``: the class's (k, 3) model keypoints per wing state (:data:`WING_MODELS`). A set
    takes every candidate that supports its pose (the duplicates of its keypoints too), so the
    same aircraft is not found twice."""
    k = len(next(iter(models.values())))
    hypotheses = []  # per wing model: (poses (H, 3), pairs (H, 2), weights (H, m))
    for model in models.values():
        poses, pairs = _hypotheses(candidates, _deck_points(camera, candidates, model), model, options)
        weights = _weights(camera, candidates, model, poses, options)
        strong = _best_per_type(weights, candidates.types, k)[1].sum(axis=1) >= options.min_support
        hypotheses.append((poses[strong], pairs[strong], weights[strong]))  # support only falls later
    remaining = np.ones(len(candidates), bool)
    sets: list[GroupedSet] = []
    while len(sets) < options.max_instances:
        top = None  # (support, best (k,), weight (k,), pose (3,), weights row (m,))
        for poses, pairs, weights in hypotheses:
            alive = np.flatnonzero(remaining[pairs].all(axis=1)) if len(pairs) else np.zeros(0, int)
            if len(alive) == 0:
                continue
            best, value = _best_per_type(weights[alive] * remaining, candidates.types, k)
            support = np.where((best >= 0).sum(axis=1) >= options.min_keypoints, value.sum(axis=1), -1.0)
            i = int(np.argmax(support))
            if support[i] >= options.min_support and (top is None or support[i] > top[0]):
                top = (float(support[i]), best[i], value[i], poses[alive[i]], weights[alive[i]])
        if top is None:
            break
        support, best, _, pose, row = top
        found = best >= 0
        xy, confidence = np.zeros((k, 2)), np.zeros(k)
        xy[found], confidence[found] = candidates.pixels[best[found]], candidates.confidence[best[found]]
        sets.append(GroupedSet(xy, confidence, support, (float(pose[0]), float(pose[1]), float(pose[2]))))
        remaining &= row <= 0
    return sets
