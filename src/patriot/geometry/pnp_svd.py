"""The paper's pose method: PnP in each camera, then SVD alignment of the model to the 3D keypoints.

For one camera (:func:`solve_pnp_svd`):

1. **PnP**: ``cv2.solvePnPRansac`` (EPnP minimal samples, SQPnP on the consensus set) finds the
   6-DoF model → camera pose despite wrong keypoints, and ``cv2.solvePnPRefineLM`` refines it
   (Levenberg–Marquardt on the reprojection error of the inliers).
2. **3D keypoints on the deck**: the model keypoints moved by that pose into the camera frame and
   from there into the deck frame (X_deck = Rᵀ·(X_cam − t) of the camera).
3. **SVD alignment**: Umeyama's rigid alignment (:func:`patriot.geometry.pose.align_rigid`) of the
   3D model keypoints to those deck points gives R_deck_model, t_deck_model. (For a rigid PnP pose
   this reproduces the composed transform exactly; it is kept as a step because the paper aligns
   keypoints and so a pipeline could hand it triangulated points instead.)
4. **Onto the deck**: (x, y) = t_deck_model[:2], the reference point dropped onto the deck; yaw =
   the heading of the aligned model's +x axis projected on the deck. Height, roll and pitch, which
   should be ~0 for an aircraft on deck, are kept in the solution's ``rigid_pose`` as a sanity check.

The covariance is the marginal (x, y, yaw) block of the 6-DoF Gauss–Newton covariance. Keypoint
weights only select keypoints (weight > 0): OpenCV's PnP is unweighted.

For several cameras (:func:`solve_pnp_svd_multi`) each camera is solved alone, as in the paper, and
the poses are fused by their covariances (information-weighted mean, yaw on the circle).

Example::

    >>> from patriot.assets import load_aircraft
    >>> from patriot.geometry.rigs import load_rig
    >>> from patriot.geometry.pose import observe_keypoints
    >>> model = load_aircraft("fa18").points("folded")
    >>> views = observe_keypoints(load_rig("island"), model, 120.0, -10.0, -2.0, min_visible=17)
    >>> solution = solve_pnp_svd(views[0], model)
    >>> round(solution.x, 6), round(solution.y, 6), round(solution.yaw_deg, 4), round(solution.rigid_pose.height_m, 6)
    (120.0, -10.0, -114.5916, 0.0)
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from patriot.geometry.camera import Camera, project_points, undistort_pixels
from patriot.geometry.pose import (
    CameraSolution,
    KeypointObservation,
    ObservationRows,
    PoseSolution,
    RigidPose,
    align_rigid,
    covariance_from_jacobian,
    project_rows,
    validate_model_points,
    yaw_of_rotation,
)
from patriot.records import wrap_rad

METHOD = "pnp-svd"
RANSAC_ITERATIONS = 200
RANSAC_CONFIDENCE = 0.999
LM_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
LM_ROUNDS = 5
FUSION_RIDGE = 1e-12  # added to each camera's covariance before inverting (m², rad²): σ ≈ 1 µm


def solve_pnp_svd(
    observation: KeypointObservation,
    model_points: np.ndarray,
    *,
    ransac_threshold_px: float = 4.0,
    min_keypoints: int = 6,
) -> PoseSolution:
    """Pose (x m, y m, yaw rad) of an aircraft from one camera's keypoints: PnP + RANSAC + LM, then SVD.

    observation: the keypoints in one camera; model_points: (k, 3) model-frame keypoints (metres).
    ransac_threshold_px: reprojection error above which a keypoint is an outlier. Fewer than
    ``min_keypoints`` used or inlier keypoints, a failed PnP or points behind the camera give
    ``success=False``. ``rigid_pose`` holds the 6-DoF pose (:class:`~patriot.geometry.pose.RigidPose`).
    """
    model_points = validate_model_points(model_points, [observation])
    if min_keypoints < 4:
        raise ValueError("min_keypoints must be at least 4 for PnP")
    observations = [observation]
    used = np.flatnonzero(observation.used)
    if len(used) < min_keypoints:
        return PoseSolution.failed(METHOD, observations, f"{len(used)} keypoints used, need {min_keypoints}")

    camera = observation.camera
    object_points = model_points[used]
    image_points, K, dist, pixel_scale = _opencv_view(camera, observation.pixels[used])
    threshold = ransac_threshold_px / pixel_scale
    try:
        found, rvec, tvec, ransac_inliers = cv2.solvePnPRansac(
            object_points,
            image_points,
            K,
            dist,
            iterationsCount=RANSAC_ITERATIONS,
            reprojectionError=threshold,
            confidence=RANSAC_CONFIDENCE,
            flags=cv2.SOLVEPNP_SQPNP,
        )
    except cv2.error as exc:
        return PoseSolution.failed(METHOD, observations, f"PnP failed ({str(exc).splitlines()[-1]})")
    if not found or ransac_inliers is None or len(ransac_inliers) < min_keypoints:
        return PoseSolution.failed(METHOD, observations, "PnP RANSAC found no consensus")

    inlier = np.zeros(len(used), dtype=bool)
    inlier[ransac_inliers.reshape(-1)] = True
    # OpenCV's LM stops on a relative decrease of the error, a few µm short of the optimum from a
    # SQPnP start, so it is restarted until the pose stops moving; each round re-tests every keypoint.
    for _ in range(LM_ROUNDS):
        previous = np.concatenate([rvec.reshape(3), tvec.reshape(3)])
        rvec, tvec = cv2.solvePnPRefineLM(
            object_points[inlier], image_points[inlier], K, dist, rvec, tvec, LM_CRITERIA
        )
        errors = _reprojection_errors(camera, object_points, observation.pixels[used], rvec, tvec)
        refined_inlier = errors <= ransac_threshold_px
        step = np.abs(np.concatenate([rvec.reshape(3), tvec.reshape(3)]) - previous).max()
        if refined_inlier.sum() >= min_keypoints and not np.array_equal(refined_inlier, inlier):
            inlier = refined_inlier
        elif step < 1e-10 * (1.0 + np.abs(previous).max()):
            break
    if inlier.sum() < min_keypoints:
        return PoseSolution.failed(
            METHOD, observations, f"{inlier.sum()} inlier keypoints, need {min_keypoints}"
        )

    R_cam_model = cv2.Rodrigues(rvec)[0]
    keypoints_cam = object_points @ R_cam_model.T + tvec.reshape(3)
    if np.any(keypoints_cam[inlier, 2] <= 0):
        return PoseSolution.failed(METHOD, observations, "inlier keypoints behind the camera")
    keypoints_deck = (keypoints_cam - camera.t) @ camera.R  # Rᵀ·(X_cam − t) per row
    R_deck_model, t_deck_model = align_rigid(object_points[inlier], keypoints_deck[inlier])

    errors = _reprojection_errors_deck(
        camera, object_points, observation.pixels[used], R_deck_model, t_deck_model
    )
    rows = ObservationRows.stack(observations).take(np.flatnonzero(inlier))
    covariance_6dof = _covariance_6dof(rows, object_points[inlier], R_deck_model, t_deck_model)
    covariance = _planar_block(covariance_6dof, R_deck_model)
    _, pitch, roll = Rotation.from_matrix(R_deck_model).as_euler("ZYX")
    mask = np.zeros(len(observation.pixels), dtype=bool)
    mask[used[inlier]] = True
    return PoseSolution(
        x=float(t_deck_model[0]),
        y=float(t_deck_model[1]),
        yaw=yaw_of_rotation(R_deck_model),
        covariance=covariance,
        residuals_px=errors,
        inlier_mask=[mask],
        rms_px=float(np.sqrt(np.mean(errors[inlier] ** 2))),
        success=bool(np.all(np.isfinite(covariance))),
        method=METHOD,
        reason=None if np.all(np.isfinite(covariance)) else "singular Jacobian",
        rigid_pose=RigidPose(
            camera=camera.name,
            R_deck_model=R_deck_model,
            t_deck_model=t_deck_model,
            rvec=rvec.reshape(3).copy(),
            tvec=tvec.reshape(3).copy(),
            covariance_6dof=covariance_6dof,
            roll_deg=math.degrees(roll),
            pitch_deg=math.degrees(pitch),
        ),
    )


def solve_pnp_svd_multi(
    observations: list[KeypointObservation],
    model_points: np.ndarray,
    *,
    ransac_threshold_px: float = 4.0,
    min_keypoints: int = 6,
) -> PoseSolution:
    """:func:`solve_pnp_svd` in every camera, the poses fused by their covariances.

    Fused (x, y, yaw) = (Σ Cᵢ⁻¹)⁻¹ Σ Cᵢ⁻¹ pᵢ over the cameras that succeeded (yaws unwrapped around
    the first one's), covariance (Σ Cᵢ⁻¹)⁻¹. ``residuals_px`` concatenates each camera's residuals
    against its own pose, NaN for the rows of cameras whose solve failed (their rows are not inliers).
    ``cameras`` holds each camera's own solution, in order.
    """
    model_points = validate_model_points(model_points, observations)
    per_camera = [
        solve_pnp_svd(o, model_points, ransac_threshold_px=ransac_threshold_px, min_keypoints=min_keypoints)
        for o in observations
    ]
    cameras = [CameraSolution(o.camera.name, s) for o, s in zip(observations, per_camera, strict=True)]
    solved = [s for s in per_camera if s.success]
    if not solved:
        failure = PoseSolution.failed(METHOD, observations, "no camera could be solved")
        failure.cameras = cameras
        return failure

    reference_yaw = solved[0].yaw
    information_sum = np.zeros((3, 3))
    weighted_sum = np.zeros(3)
    for solution in solved:
        information = np.linalg.inv(solution.covariance + FUSION_RIDGE * np.eye(3))
        pose = np.array([solution.x, solution.y, reference_yaw + wrap_rad(solution.yaw - reference_yaw)])
        information_sum += information
        weighted_sum += information @ pose
    covariance = np.linalg.inv(information_sum)
    fused = covariance @ weighted_sum

    residuals = [
        s.residuals_px if s.success else np.full(int(o.used.sum()), np.nan)
        for o, s in zip(observations, per_camera, strict=True)
    ]
    inlier_residuals = np.concatenate(
        [
            s.residuals_px[s.inlier_mask[0][o.used]]
            for o, s in zip(observations, per_camera, strict=True)
            if s.success
        ]
    )
    return PoseSolution(
        x=float(fused[0]),
        y=float(fused[1]),
        yaw=wrap_rad(float(fused[2])),
        covariance=0.5 * (covariance + covariance.T),
        residuals_px=np.concatenate(residuals),
        inlier_mask=[s.inlier_mask[0] for s in per_camera],
        rms_px=float(np.sqrt(np.mean(inlier_residuals**2))),
        success=True,
        method=METHOD,
        cameras=cameras,
    )


def _opencv_view(camera: Camera, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Image points, K, distortion and px-per-unit for OpenCV's PnP, which ignores the skew K[0][1].

    Without skew: the pixels with the camera's own K and distortion (errors in px). With skew: the
    undistorted normalized coordinates with K = I and no distortion (errors in units of 1/f).
    """
    if camera.K[0, 1] == 0.0:
        return np.ascontiguousarray(pixels, dtype=float), camera.K, camera.dist, 1.0
    normalized = undistort_pixels(camera, pixels)
    return normalized, np.eye(3), np.zeros(5), float(0.5 * (camera.K[0, 0] + camera.K[1, 1]))


def _reprojection_errors(
    camera: Camera, object_points: np.ndarray, pixels: np.ndarray, rvec: np.ndarray, tvec: np.ndarray
) -> np.ndarray:
    """(n,) px errors of the model → camera pose (rvec, tvec), through the deck frame."""
    R_cam_model = cv2.Rodrigues(rvec)[0]
    R_deck_model = camera.R.T @ R_cam_model
    t_deck_model = camera.R.T @ (tvec.reshape(3) - camera.t)
    return _reprojection_errors_deck(camera, object_points, pixels, R_deck_model, t_deck_model)


def _reprojection_errors_deck(
    camera: Camera, object_points: np.ndarray, pixels: np.ndarray, R_deck_model: np.ndarray, t: np.ndarray
) -> np.ndarray:
    """(n,) px errors of the model placed on the deck by (R_deck_model, t); inf behind the camera."""
    projected, depth = project_points(camera, object_points @ R_deck_model.T + t)
    errors = np.linalg.norm(projected - pixels, axis=1)
    return np.where(depth > 0, errors, np.inf)


def _covariance_6dof(
    rows: ObservationRows, object_points: np.ndarray, R_deck_model: np.ndarray, t_deck_model: np.ndarray
) -> np.ndarray:
    """(6, 6) covariance of (t_deck_model, δ), δ a deck-frame rotation vector: R = exp([δ]×)·R_deck_model."""
    rotated = object_points @ R_deck_model.T
    pixels, _, d_pixel = project_rows(rows, rotated + t_deck_model)
    # d X / d δ = −[R·M]× : the derivative of δ × (R·M).
    skew = np.zeros((len(rotated), 3, 3))
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -rotated[:, 2], rotated[:, 1], -rotated[:, 0]
    skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = rotated[:, 2], -rotated[:, 1], rotated[:, 0]
    jacobian = np.concatenate([d_pixel, -d_pixel @ skew], axis=2).reshape(-1, 6)
    return covariance_from_jacobian(jacobian, (pixels - rows.pixels).reshape(-1))


def _planar_block(covariance_6dof: np.ndarray, R_deck_model: np.ndarray) -> np.ndarray:
    """(3, 3) covariance of (x, y, yaw) from the 6-DoF one, yaw = atan2 of the nose axis c = R[:, 0]."""
    cx, cy, cz = R_deck_model[:, 0]
    rho2 = cx * cx + cy * cy
    G = np.zeros((3, 6))
    G[0, 0] = G[1, 1] = 1.0
    G[2, 3:] = np.array([-cx * cz, -cy * cz, rho2]) / rho2  # d yaw / d δ
    return G @ covariance_6dof @ G.T
