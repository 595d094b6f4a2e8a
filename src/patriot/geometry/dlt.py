"""The normalized (Hartley) Direct Linear Transform and the decomposition of its projection matrix.

A 3×4 projection matrix P maps homogeneous deck points to homogeneous pixels, P ~ K·[R | t] (SPEC 1
without distortion). :func:`dlt_projection_matrix` solves it linearly from ≥ 6 non-coplanar
3D–2D correspondences after Hartley's normalization (Hartley & Zisserman, *Multiple View Geometry*,
2nd ed., algorithm 7.1); :func:`decompose_projection_matrix` splits it into K, R, t with SciPy's RQ
decomposition; :func:`ransac_dlt` finds the points that agree on one DLT camera (MSAC with local
optimization), and :func:`is_degenerate_for_dlt` tells the point sets the DLT cannot solve.

>>> import numpy as np
>>> K = np.array([[1000.0, 0, 960], [0, 1000, 540], [0, 0, 1]])
>>> P = K @ np.hstack([np.eye(3), [[0.0], [0.0], [10.0]]])
>>> X = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, 0, 1], [0, 1, 1.0]])
>>> uv = project_with_matrix(P, X)[0]
>>> K2, R2, t2 = decompose_projection_matrix(dlt_projection_matrix(X, uv))
>>> bool(np.allclose(K2, K) and np.allclose(R2, np.eye(3)) and np.allclose(t2, [0, 0, 10]))
True
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from patriot.errors import PatriotError

MIN_POINTS = 6  # a DLT sample: 11 unknowns, 2 equations per point
FLATNESS_TOLERANCE = 1e-3  # thinnest / widest RMS extent below this counts as flat (coplanar, collinear)


def normalizing_transform(points: np.ndarray) -> np.ndarray:
    """Hartley's similarity for (n, d) points: centroid to the origin, mean distance √d.

    Returns the (d+1, d+1) homogeneous matrix T with T·[p; 1] the normalized point.
    """
    points = np.asarray(points, dtype=float)
    dim = points.shape[1]
    centroid = points.mean(axis=0)
    mean_distance = np.linalg.norm(points - centroid, axis=1).mean()
    scale = np.sqrt(dim) / mean_distance if mean_distance > 0 else 1.0
    transform = np.eye(dim + 1)
    transform[:dim, :dim] *= scale
    transform[:dim, dim] = -scale * centroid
    return transform


def dlt_projection_matrix(points_deck: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """(3, 4) projection matrix from (n, 3) deck points (m) and their (n, 2) pixels, n ≥ 6.

    Linear least squares (SVD null vector of the 2n × 12 DLT system) on Hartley-normalized
    coordinates, then denormalized. The scale and sign of P are arbitrary; the caller checks that
    the points are not coplanar (the system is then rank-deficient).
    """
    points_deck = np.asarray(points_deck, dtype=float).reshape(-1, 3)
    pixels = np.asarray(pixels, dtype=float).reshape(-1, 2)
    T_world = normalizing_transform(points_deck)
    T_image = normalizing_transform(pixels)
    X = np.column_stack([points_deck, np.ones(len(points_deck))]) @ T_world.T
    uvw = np.column_stack([pixels, np.ones(len(pixels))]) @ T_image.T
    u, v = uvw[:, 0:1], uvw[:, 1:2]
    zeros = np.zeros_like(X)
    # For each point: [Xᵀ 0 -u·Xᵀ] and [0 Xᵀ -v·Xᵀ] times the stacked rows of P.
    system = np.vstack([np.hstack([X, zeros, -u * X]), np.hstack([zeros, X, -v * X])])
    P_normalized = np.linalg.svd(system)[2][-1].reshape(3, 4)
    return np.linalg.solve(T_image, P_normalized @ T_world)


def decompose_projection_matrix(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split P ~ K·[R | t] into K (3, 3) upper-triangular with positive diagonal and K[2][2] = 1,
    R (3, 3) a rotation (det +1) and t (3,) metres.

    P's overall sign is chosen so that det(R) = +1, which makes the scale λ in P = λ·K·[R | t]
    positive: points in front of the camera then have positive depth (R·X + t)_z.
    Raises ``ValueError`` when the left 3 × 3 block of P is singular.
    """
    P = np.asarray(P, dtype=float).reshape(3, 4)
    M = P[:, :3]
    det = np.linalg.det(M)
    if not np.isfinite(det) or abs(det) <= 1e-12 * np.linalg.norm(M) ** 3:
        raise ValueError("projection matrix has a singular 3x3 block")
    if det < 0:
        P = -P
        M = P[:, :3]
    K, R = scipy.linalg.rq(M)
    signs = np.diag(np.sign(np.diag(K)))
    K, R = K @ signs, signs @ R  # signs² = I, so K·R is unchanged
    scale = K[2, 2]
    K = K / scale
    t = np.linalg.solve(K, P[:, 3]) / scale
    K[1, 0] = K[2, 0] = K[2, 1] = 0.0
    return K, R, t


def project_with_matrix(P: np.ndarray, points_deck: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project (n, 3) deck points with a (3, 4) P: (n, 2) pixels and (n,) homogeneous w.

    For a P with det(P[:, :3]) > 0, w > 0 exactly for points in front of the camera.
    """
    points_deck = np.asarray(points_deck, dtype=float).reshape(-1, 3)
    homogeneous = np.column_stack([points_deck, np.ones(len(points_deck))]) @ np.asarray(P).T
    w = homogeneous[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        pixels = homogeneous[:, :2] / w[:, None]
    return pixels, w


def principal_extents(points: np.ndarray) -> np.ndarray:
    """RMS extents of (n, d) points along their principal axes, (d,) descending (SVD of the centred set)."""
    points = np.asarray(points, dtype=float)
    centred = points - points.mean(axis=0)
    extents = np.linalg.svd(centred, compute_uv=False) / np.sqrt(len(points))
    return np.pad(extents, (0, points.shape[1] - len(extents)))


def is_coplanar(points_deck: np.ndarray) -> bool:
    """True when (n, 3) points lie (nearly) in one plane: thinnest extent < FLATNESS_TOLERANCE · widest."""
    extents = principal_extents(points_deck)
    return bool(extents[2] <= FLATNESS_TOLERANCE * extents[0])


def is_degenerate_for_dlt(points_deck: np.ndarray) -> bool:
    """True when (n, 3) points cannot fix a DLT projection matrix: all of them, or all but one, coplanar.

    Points in a plane fix only the plane's homography (8 of P's 11 unknowns); one point off it adds
    2 equations for the 3 left, so it fits any of a one-parameter family of cameras exactly.
    """
    points_deck = np.asarray(points_deck, dtype=float)
    if len(points_deck) < MIN_POINTS or is_coplanar(points_deck):
        return True
    return any(is_coplanar(np.delete(points_deck, i, axis=0)) for i in range(len(points_deck)))


def matrix_reprojection_errors(P: np.ndarray, points_deck: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """(n,) reprojection errors under a projection matrix normalized to det(P[:, :3]) > 0; inf behind."""
    projected, w = project_with_matrix(P, points_deck)
    errors = np.linalg.norm(projected - pixels, axis=1)
    return np.where(w > 0, errors, np.inf)


def oriented_dlt(points_deck: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """:func:`dlt_projection_matrix` with the sign that makes det(P[:, :3]) > 0 (points in front: w > 0)."""
    P = dlt_projection_matrix(points_deck, pixels)
    return -P if np.linalg.det(P[:, :3]) < 0 else P


def ransac_dlt(
    points_deck: np.ndarray,
    pixels: np.ndarray,
    threshold_px: float,
    rng: np.random.Generator,
    confidence: float = 0.999,
    min_iterations: int = 100,
    max_iterations: int = 2000,
) -> np.ndarray:
    """(n,) bool inliers of the best DLT camera: MSAC over 6-point samples with local optimization.

    The MSAC score is the sum of squared errors truncated at the threshold. Each sample that beats
    the best score is refitted on the points within twice the threshold while that lowers the
    score (LO-RANSAC, Chum, Matas & Kittler 2003): a DLT from 6 noisy points is rough, the refit
    from all its inliers is not. Degenerate samples (5 or 6 points in a plane) are skipped; the number of samples adapts to the
    inlier share so that an all-inlier sample is drawn with probability ``confidence``.
    """
    n = len(points_deck)
    best_score, best_inliers = np.inf, None
    needed, drawn = max_iterations, 0
    while drawn < max(needed, min_iterations) and drawn < max_iterations:
        drawn += 1
        sample = np.zeros(n, dtype=bool)
        sample[rng.choice(n, MIN_POINTS, replace=False)] = True
        if is_degenerate_for_dlt(points_deck[sample]):
            continue
        if _locally_optimized(points_deck, pixels, sample, threshold_px, refits=0)[0] >= best_score:
            continue
        best_score, best_inliers = _locally_optimized(points_deck, pixels, sample, threshold_px)
        share = best_inliers.mean()
        if share >= 1.0:
            break
        if share > 0:
            needed = int(np.ceil(np.log(1 - confidence) / np.log1p(-(share**MIN_POINTS))))
    if best_inliers is None:
        raise PatriotError(
            "every 6-point sample of the deck points is coplanar: add points off the deck plane"
        )
    return best_inliers


def _locally_optimized(
    points_deck: np.ndarray, pixels: np.ndarray, sample: np.ndarray, threshold_px: float, refits: int = 5
) -> tuple[float, np.ndarray]:
    """MSAC score and (n,) bool inliers of the DLT fitted to ``sample`` (n,) bool, then refitted up
    to ``refits`` times on the points within twice the threshold while that lowers the score."""
    best_score, best_inliers = np.inf, sample
    fit_on = sample
    for _ in range(1 + refits):
        if is_degenerate_for_dlt(points_deck[fit_on]):
            break
        errors = matrix_reprojection_errors(
            oriented_dlt(points_deck[fit_on], pixels[fit_on]), points_deck, pixels
        )
        score = float(np.sum(np.minimum(errors, threshold_px) ** 2))
        if score >= best_score:
            break
        best_score, best_inliers = score, errors <= threshold_px
        fit_on = errors <= 2.0 * threshold_px
    return best_score, best_inliers
