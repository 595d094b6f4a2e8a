"""Camera calibration from known deck points seen in one image (SPEC 4, ``patriot calibrate``).

Without known intrinsics: LO-RANSAC over 6-point normalized DLT solutions (:mod:`.dlt`) at 4×
the RANSAC threshold (the DLT has no distortion), the consensus DLT decomposed into K, R, t, then
Levenberg–Marquardt (``scipy.optimize.least_squares(method="lm")``) of fx, fy, cx, cy, distortion
and pose; the skew is fixed at 0, as in ``cv2.calibrateCamera``. With known intrinsics (K and
distortion from a camera file): OpenCV's ``cv2.solvePnPRansac`` on undistorted points (coplanar
points are fine), then LM of the pose only. Either way the inliers are then re-selected with the
refined camera through gates of 4×, 2×, 1× the threshold (fitting at most k1, k2 meanwhile, so
that no high-order term bends onto a mislabeled point), and finally refitted with the full
distortion model and re-selected at the threshold until they settle. A result with fewer than
half the points as inliers is refused rather than returned.

Distortion rule (``distortion_terms="auto"``), from fits of 1-px-noisy points through the rig's
cameras with mild to strong (≈ 15 % at the corners) distortion, judged by the projection error
over the whole visible deck: fewer than 10 points refine no distortion, 10–29 refine k1, 30–99
k1, k2, 100 or more k1, k2, p1, p2. k3 is never chosen automatically: with tens of points it
overfits the image corners (ask for it with ``distortion_terms=5``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from scipy.optimize import least_squares

from patriot.errors import PatriotError
from patriot.geometry.camera import Camera, project_points, undistort_pixels
from patriot.geometry.dlt import (
    FLATNESS_TOLERANCE,
    MIN_POINTS,
    decompose_projection_matrix,
    is_degenerate_for_dlt,
    oriented_dlt,
    principal_extents,
    project_with_matrix,
    ransac_dlt,
)

DISTORTION_NAMES = ("k1", "k2", "p1", "p2", "k3")
DISTORTION_CHOICES = (0, 1, 2, 4, 5)  # nested prefixes of DISTORTION_NAMES
AUTO_DISTORTION = ((100, 4), (30, 2), (10, 1))  # (at least this many points, refine this many terms)
MIN_POINTS_KNOWN_INTRINSICS = 4
DEFAULT_RANSAC_THRESHOLD_PX = 5.0
MAX_REFITS = 10
ROBUST_SCALES = (4.0, 2.0, 1.0)  # inlier gates while the inliers settle, in RANSAC thresholds


@dataclass
class CalibrationResult:
    """A calibrated camera and how well it explains the points.

    errors_px: (n,) reprojection error of every input point, pixels (inf behind the camera);
    inliers: (n,) bool, the points the camera was fitted to; refined: names of the parameters the
    final least squares adjusted (e.g. ``("fx", "fy", "cx", "cy", "k1", "k2", "rotation",
    "translation")``).
    """

    camera: Camera
    errors_px: np.ndarray
    inliers: np.ndarray
    refined: tuple[str, ...]

    @property
    def rms_px(self) -> float:
        """Root-mean-square reprojection error over the inliers, pixels (as cv2.calibrateCamera)."""
        return float(np.sqrt(np.mean(self.errors_px[self.inliers] ** 2)))

    @property
    def max_px(self) -> float:
        """Worst inlier reprojection error, pixels."""
        return float(self.errors_px[self.inliers].max())

    @property
    def worst_index(self) -> int:
        """Row index of the worst inlier."""
        return int(np.flatnonzero(self.inliers)[np.argmax(self.errors_px[self.inliers])])

    @property
    def rejected(self) -> np.ndarray:
        """Row indices of the points RANSAC rejected, (k,) int."""
        return np.flatnonzero(~self.inliers)


def distortion_terms_for(n_points: int) -> int:
    """How many distortion terms ``n_points`` correspondences support (the module's rule)."""
    return next((terms for least, terms in AUTO_DISTORTION if n_points >= least), 0)


def check_correspondences(
    points_deck: np.ndarray,
    pixels: np.ndarray,
    width: int,
    height: int,
    labels: Sequence[str],
    known_intrinsics: bool,
) -> None:
    """Raise a one-line :class:`PatriotError` for input no camera can be solved from."""
    n = len(points_deck)
    if pixels.shape != (n, 2) or points_deck.shape != (n, 3):
        raise PatriotError(
            f"need (n, 3) deck points and (n, 2) pixels, got {points_deck.shape} and {pixels.shape}"
        )
    for row in range(n):
        if not (np.all(np.isfinite(points_deck[row])) and np.all(np.isfinite(pixels[row]))):
            raise PatriotError(f"{labels[row]}: not a finite number")
        u, v = pixels[row]
        if not (-0.5 <= u <= width - 0.5 and -0.5 <= v <= height - 0.5):
            raise PatriotError(
                f"{labels[row]}: pixel ({u:g}, {v:g}) is outside the {width}x{height} image "
                "(wrong image size?)"
            )
    needed = MIN_POINTS_KNOWN_INTRINSICS if known_intrinsics else MIN_POINTS
    if n < needed:
        how = "with known intrinsics" if known_intrinsics else "without known intrinsics"
        raise PatriotError(f"calibration needs at least {needed} points {how}, got {n}")
    extents = principal_extents(points_deck)
    if extents[1] <= FLATNESS_TOLERANCE * extents[0]:
        raise PatriotError(f"the {n} deck points are collinear (or coincide): they cannot fix a camera")
    if not known_intrinsics and is_degenerate_for_dlt(points_deck):
        which = "coplanar" if extents[2] <= FLATNESS_TOLERANCE * extents[0] else "all coplanar but one"
        raise PatriotError(
            f"the {n} deck points are {which}: DLT needs 2 or more points off the plane (e.g. on the "
            "island or aircraft), or known intrinsics (K and distortion from a camera file)"
        )
    pixel_extents = principal_extents(pixels)
    if pixel_extents[1] <= FLATNESS_TOLERANCE * pixel_extents[0]:
        raise PatriotError(f"the {n} pixels are collinear (or coincide): they cannot fix a camera")


def reprojection_errors(camera: Camera, points_deck: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """(n,) pixel distance between each projected deck point and its observed pixel; inf behind."""
    projected, depth = project_points(camera, points_deck)
    errors = np.linalg.norm(projected - pixels, axis=1)
    return np.where(depth > 0, errors, np.inf)


def camera_from_dlt(P: np.ndarray, name: str, width: int, height: int) -> Camera:
    """A distortion-free camera from a projection matrix; the skew is set to 0."""
    try:
        K, R, t = decompose_projection_matrix(P)
    except ValueError:
        raise PatriotError("the points do not determine a camera (degenerate DLT solution)") from None
    K[0, 1] = 0.0
    return Camera(name, width, height, K, np.zeros(5), R, t)


def refine_camera(
    camera: Camera,
    points_deck: np.ndarray,
    pixels: np.ndarray,
    distortion_terms: int,
    free_intrinsics: bool = True,
) -> Camera:
    """Levenberg–Marquardt (MINPACK) on the reprojection error of (n, 3) deck points and (n, 2) pixels.

    Free: the pose (a rotation increment on ``camera.R`` as a Rodrigues vector, and t), plus, with
    ``free_intrinsics``, fx, fy, cx, cy and the first ``distortion_terms`` of (k1, k2, p1, p2, k3),
    the other terms then being 0; the skew stays as in ``camera``.
    """
    R0 = camera.R
    n_distortion = distortion_terms if free_intrinsics else 0

    def unpack(params: np.ndarray) -> Camera:
        K, dist = camera.K.copy(), camera.dist.copy()
        if free_intrinsics:
            K[0, 0], K[1, 1], K[0, 2], K[1, 2] = params[:4]
            dist[:] = 0.0
            dist[:n_distortion] = params[4 : 4 + n_distortion]
        rotation = cv2.Rodrigues(params[-6:-3])[0] @ R0
        return Camera(camera.name, camera.width, camera.height, K, dist, rotation, params[-3:])

    def residuals(params: np.ndarray) -> np.ndarray:
        projected, _ = project_points(unpack(params), points_deck)
        return (projected - pixels).ravel()

    intrinsics = [camera.K[0, 0], camera.K[1, 1], camera.K[0, 2], camera.K[1, 2]] if free_intrinsics else []
    start = np.concatenate([intrinsics, camera.dist[:n_distortion], np.zeros(3), camera.t])
    if 2 * len(points_deck) < len(start):
        raise PatriotError(
            f"{len(points_deck)} points cannot fix {len(start)} camera parameters; "
            "add points or refine fewer distortion terms"
        )
    fit = least_squares(residuals, start, method="lm", x_scale="jac", ftol=1e-15, xtol=1e-15, gtol=1e-15)
    return unpack(fit.x)


def pose_from_known_intrinsics(
    intrinsics: Camera, points_deck: np.ndarray, pixels: np.ndarray, threshold_px: float, seed: int
) -> tuple[Camera, np.ndarray]:
    """Camera pose by ``cv2.solvePnPRansac`` on undistorted points (K, dist from ``intrinsics``).

    Returns the camera (intrinsics' K, dist, size) and (n,) bool inliers. Works on coplanar points.
    """
    normalized = undistort_pixels(intrinsics, pixels)  # applies K⁻¹ with skew, which OpenCV ignores
    focal = float(np.sqrt(intrinsics.K[0, 0] * intrinsics.K[1, 1]))
    cv2.setRNGSeed(seed)
    ok, rvec, tvec, inlier_rows = cv2.solvePnPRansac(
        points_deck,
        normalized,
        np.eye(3),
        None,
        iterationsCount=2000,
        reprojectionError=threshold_px / focal,
        confidence=0.999,
    )
    if not ok or inlier_rows is None:
        raise PatriotError("no camera pose fits the points with the given intrinsics")
    inliers = np.zeros(len(points_deck), dtype=bool)
    inliers[inlier_rows.ravel()] = True
    R = cv2.Rodrigues(rvec)[0]
    camera = Camera(
        intrinsics.name, intrinsics.width, intrinsics.height, intrinsics.K, intrinsics.dist, R, tvec.ravel()
    )
    return camera, inliers


def calibrate_camera(
    points_deck: np.ndarray,
    pixels: np.ndarray,
    *,
    width: int = 1920,
    height: int = 1080,
    name: str = "camera",
    intrinsics: Camera | None = None,
    ransac_threshold_px: float = DEFAULT_RANSAC_THRESHOLD_PX,
    distortion_terms: int | Literal["auto"] = "auto",
    labels: Sequence[str] | None = None,
    seed: int = 0,
) -> CalibrationResult:
    """Calibrate one camera from (n, 3) deck points (metres) and the (n, 2) pixels that show them.

    ``intrinsics``: a camera whose K and distortion are known (its width and height are used, its
    pose is ignored); then only the pose is solved and coplanar points suffice. Otherwise n ≥ 6
    non-coplanar points give K, distortion (``distortion_terms``: "auto" for the module's rule, or
    0, 1, 2, 4, 5) and pose. Points whose reprojection error exceeds ``ransac_threshold_px`` are
    rejected. ``labels`` name the rows in error messages (default "point 1", ...).
    Raises :class:`PatriotError` for degenerate input, naming the problem.
    """
    points_deck = np.asarray(points_deck, dtype=float)
    pixels = np.asarray(pixels, dtype=float)
    labels = list(labels) if labels is not None else [f"point {i + 1}" for i in range(len(points_deck))]
    if not ransac_threshold_px > 0:
        raise PatriotError(
            f"the RANSAC threshold must be a positive number of pixels, got {ransac_threshold_px}"
        )
    if intrinsics is not None:
        if distortion_terms != "auto":
            raise PatriotError("distortion terms cannot be refined when the intrinsics are given")
        width, height = intrinsics.width, intrinsics.height
    elif distortion_terms != "auto" and distortion_terms not in DISTORTION_CHOICES:
        raise PatriotError(
            f"distortion terms must be 'auto' or one of {DISTORTION_CHOICES}, got {distortion_terms!r}"
        )
    check_correspondences(points_deck, pixels, width, height, labels, known_intrinsics=intrinsics is not None)

    def terms_for(count: int) -> int:
        if intrinsics is not None:
            return 0
        return distortion_terms_for(count) if distortion_terms == "auto" else int(distortion_terms)

    if intrinsics is not None:
        known = Camera(name, width, height, intrinsics.K, intrinsics.dist, np.eye(3), np.zeros(3))
        camera, inliers = pose_from_known_intrinsics(known, points_deck, pixels, ransac_threshold_px, seed)
    else:
        camera, inliers = _initial_camera(points_deck, pixels, ransac_threshold_px, name, width, height, seed)
    # Re-select the inliers with gates that shrink to the RANSAC threshold, refitting on them each
    # time, so that good points the DLT consensus missed (it has no distortion) come back while
    # points beyond the gate get no weight. At most k1, k2 here: the higher terms could bend the
    # image corners onto a mislabeled point before the inliers are settled.
    needed = MIN_POINTS if intrinsics is None else MIN_POINTS_KNOWN_INTRINSICS
    for scale in ROBUST_SCALES:
        settling_terms = min(2, terms_for(int(inliers.sum())))
        camera = refine_camera(
            camera, points_deck[inliers], pixels[inliers], settling_terms, free_intrinsics=intrinsics is None
        )
        errors = reprojection_errors(camera, points_deck, pixels)
        gated = errors <= scale * ransac_threshold_px
        if gated.sum() >= needed:
            inliers = gated
    for _ in range(MAX_REFITS):
        count = int(inliers.sum())
        if count < max(needed, len(points_deck) / 2):
            raise PatriotError(
                f"only {count} of {len(points_deck)} points agree on one camera within "
                f"{ransac_threshold_px:g} px (need {needed} and half of them): check the points and the "
                "image size, or raise the threshold"
            )
        if intrinsics is None and is_degenerate_for_dlt(points_deck[inliers]):
            raise PatriotError(
                f"the {count} points that agree on one camera are (all but one) coplanar: add points off "
                "the deck plane"
            )
        terms = terms_for(count)
        camera = refine_camera(camera, points_deck[inliers], pixels[inliers], terms, intrinsics is None)
        errors = reprojection_errors(camera, points_deck, pixels)
        settled = errors <= ransac_threshold_px
        if np.array_equal(settled, inliers):
            break
        inliers = settled
    camera.validate("calibration")
    refined = ("fx", "fy", "cx", "cy", *DISTORTION_NAMES[:terms]) if intrinsics is None else ()
    return CalibrationResult(camera, errors, inliers, (*refined, "rotation", "translation"))


def _initial_camera(
    points_deck: np.ndarray,
    pixels: np.ndarray,
    threshold_px: float,
    name: str,
    width: int,
    height: int,
    seed: int,
) -> tuple[Camera, np.ndarray]:
    """Distortion-free camera from the DLT RANSAC consensus, and that consensus, (n,) bool.

    The consensus uses a looser threshold than the final inliers (``ROBUST_SCALES[0]`` times), since
    the DLT cannot model the distortion that the later fits do.
    """
    loose_px = ROBUST_SCALES[0] * threshold_px
    inliers = ransac_dlt(points_deck, pixels, loose_px, np.random.default_rng(seed))
    if is_degenerate_for_dlt(points_deck[inliers]):
        # Points that fit a camera only behind it: a left-handed deck or image frame.
        projected, w = project_with_matrix(oriented_dlt(points_deck, pixels), points_deck)
        if np.mean(w < 0) > 0.5 and np.median(np.linalg.norm(projected - pixels, axis=1)) <= loose_px:
            raise PatriotError(
                "the points imply a mirrored camera: check the deck axes (x to the bow, y to port, "
                "z up) and the pixel axes (u right, v down)"
            )
        raise PatriotError(
            f"no 6 non-coplanar points agree on one distortion-free camera within {loose_px:g} px: "
            "check the points or raise the threshold"
        )
    P = oriented_dlt(points_deck[inliers], pixels[inliers])
    return camera_from_dlt(P, name, width, height), inliers
