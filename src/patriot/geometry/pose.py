"""Records and shared maths of the keypoint pose solvers (:mod:`deck_pose`, :mod:`pnp_svd`).

A solver takes :class:`KeypointObservation` s (one per camera that saw the aircraft: the 17 keypoint
pixels and their confidences) plus the aircraft's (17, 3) model keypoints, and returns a
:class:`PoseSolution`: the pose on the deck (x, y in metres, yaw in radians, SPEC 1), its (3, 3)
covariance and the per-keypoint reprojection residuals.

Frames: ``model`` (origin at the reference point, +x nose, +y left wing, +z up), ``deck`` (SPEC 1)
and ``cam`` (OpenCV). ``R_deck_model`` maps model → deck: ``X_deck = R_deck_model · X_model + t``.

The helpers here are shared by both solvers: Umeyama's rigid alignment (:func:`align_rigid`, NumPy
SVD), a projection of many (camera, point) rows at once with its analytic Jacobian
(:func:`project_rows`, the same model as :func:`patriot.geometry.camera.project_points`), and the
Gauss–Newton covariance (:func:`covariance_from_jacobian`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from patriot.geometry.camera import Camera, in_image, project_points
from patriot.records import DeckPose, Keypoints, wrap_rad


@dataclass
class KeypointObservation:
    """One camera's view of one aircraft's keypoints.

    pixels: (k, 2) px (SPEC 1 pixel convention); rows of missing keypoints may be NaN.
    weights: (k,) >= 0 per-keypoint confidence; 0 = missing/unused. A row is *used* when its weight
    is > 0 and its pixel is finite.
    """

    camera: Camera
    pixels: np.ndarray
    weights: np.ndarray

    def __post_init__(self) -> None:
        self.pixels = np.asarray(self.pixels, dtype=float)
        self.weights = np.asarray(self.weights, dtype=float)
        if self.pixels.ndim != 2 or self.pixels.shape[1] != 2:
            raise ValueError(f"KeypointObservation: pixels must be (k, 2), got {self.pixels.shape}")
        if self.weights.shape != (len(self.pixels),):
            raise ValueError(
                f"KeypointObservation: weights must be ({len(self.pixels)},), got {self.weights.shape}"
            )
        if not np.all(np.isfinite(self.weights)) or np.any(self.weights < 0):
            raise ValueError("KeypointObservation: weights must be finite and >= 0")

    @property
    def used(self) -> np.ndarray:
        """(k,) bool: weight > 0 and a finite pixel."""
        return (self.weights > 0) & np.all(np.isfinite(self.pixels), axis=1)

    @classmethod
    def from_keypoints(cls, keypoints: Keypoints, camera: Camera) -> KeypointObservation:
        """Wrap a :class:`patriot.records.Keypoints` (confidence becomes the weight)."""
        if keypoints.camera != camera.name:
            raise ValueError(f"keypoints are from camera {keypoints.camera!r}, not {camera.name!r}")
        return cls(camera, keypoints.xy, keypoints.confidence)


@dataclass(frozen=True)
class DeckFit:
    """How the deck solver's robust least squares went (method ``deck``).

    seed: (3,) its start (x m, y m, yaw rad): the closed-form seed or the caller's ``init``.
    sigma_px: σ̂, the median-based noise scale of the weighted reprojection errors, px.
    inlier_threshold_px: the outlier cut ``max(3·f_scale_px, 3.5·σ̂)``, px.
    nfev: residual evaluations of the last refinement.
    """

    seed: np.ndarray
    sigma_px: float
    inlier_threshold_px: float
    nfev: int


@dataclass(frozen=True)
class RigidPose:
    """The 6-DoF pose behind a one-camera PnP solution (method ``pnp-svd``).

    camera: the name of the camera it was solved in. R_deck_model (3, 3), t_deck_model (3,) m:
    ``X_deck = R_deck_model · X_model + t_deck_model``. rvec (3,) rad (Rodrigues), tvec (3,) m: the
    model → camera pose as OpenCV returns it. covariance_6dof: (6, 6) of (t_deck_model m, δ rad), δ a
    small deck-frame rotation vector. roll_deg, pitch_deg: the aligned model's tilt (ZYX Euler
    angles), degrees; like :attr:`height_m` ~0 for an aircraft on deck, a sanity check.
    """

    camera: str
    R_deck_model: np.ndarray
    t_deck_model: np.ndarray
    rvec: np.ndarray
    tvec: np.ndarray
    covariance_6dof: np.ndarray
    roll_deg: float
    pitch_deg: float

    @property
    def height_m(self) -> float:
        """Height of the model's reference point above the deck, metres."""
        return float(self.t_deck_model[2])


@dataclass(frozen=True)
class CameraSolution:
    """One camera's own solution inside a multi-camera fusion: the camera's name and its answer."""

    camera: str
    solution: PoseSolution


@dataclass
class PoseSolution:
    """A solver's answer for one aircraft.

    x, y: deck metres of the reference point; yaw: radians CCW from +x, wrapped to (-pi, pi].
    covariance: (3, 3) of (x m, y m, yaw rad): σ²·(JᵀJ)⁻¹ from the Jacobian J of the inlier
    residuals at the optimum, σ² the residual variance of the inliers (so it scales with pixel noise).
    residuals_px: (n_used,) reprojection error (px) of every used keypoint row, observations in
    order. inlier_mask: per observation, (k,) bool: used and not rejected as an outlier.
    rms_px: RMS reprojection error over the inliers. ``success`` False means: skip this solve
    (``reason`` says why; the numbers are NaN). ``reason`` is also set on a solution whose
    covariance came out singular.

    What each solver adds: ``deck_fit`` (method ``deck``), ``rigid_pose`` (``pnp-svd`` in one
    camera), ``cameras`` (``pnp-svd`` fused over several: every camera's own solution, in order).
    """

    x: float
    y: float
    yaw: float
    covariance: np.ndarray
    residuals_px: np.ndarray
    inlier_mask: list[np.ndarray]
    rms_px: float
    success: bool
    method: str
    reason: str | None = None
    deck_fit: DeckFit | None = None
    rigid_pose: RigidPose | None = None
    cameras: list[CameraSolution] = field(default_factory=list)

    @property
    def yaw_deg(self) -> float:
        """Yaw in degrees, (-180, 180]."""
        return math.degrees(self.yaw)

    @property
    def n_inliers(self) -> int:
        """Keypoint rows used and not rejected as outliers, over all observations."""
        return int(sum(int(np.count_nonzero(m)) for m in self.inlier_mask))

    @property
    def n_used(self) -> int:
        """Keypoint rows used (weight > 0, finite pixel) over all observations: ``len(residuals_px)``,
        so 0 for a failed solve, which has no residuals."""
        return len(self.residuals_px)

    @classmethod
    def failed(cls, method: str, observations: list[KeypointObservation], reason: str) -> PoseSolution:
        """A ``success=False`` solution (NaN pose) whose ``reason`` says why."""
        return cls(
            x=math.nan,
            y=math.nan,
            yaw=math.nan,
            covariance=np.full((3, 3), np.nan),
            residuals_px=np.zeros(0),
            inlier_mask=[np.zeros(len(o.pixels), dtype=bool) for o in observations],
            rms_px=math.nan,
            success=False,
            method=method,
            reason=reason,
        )

    def to_deck_pose(self, asset_id: str, class_name: str, confidence: float = 1.0) -> DeckPose:
        """The solution as a :class:`patriot.records.DeckPose` (yaw in degrees, covariance kept)."""
        return DeckPose(
            id=asset_id,
            class_name=class_name,
            x=self.x,
            y=self.y,
            yaw_deg=self.yaw_deg,
            confidence=confidence,
            covariance=self.covariance,
        )


def rotation_z(yaw: float) -> np.ndarray:
    """(3, 3) rotation by ``yaw`` radians about +z (deck up)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_of_rotation(R_deck_model: np.ndarray) -> float:
    """Heading of the model's +x axis (the nose) projected on the deck, radians in (-pi, pi]."""
    return wrap_rad(math.atan2(R_deck_model[1, 0], R_deck_model[0, 0]))


def planar_pose_to_deck(model_points: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
    """(k, 3) model points → (k, 3) deck points for an aircraft level on the deck at (x, y, yaw)."""
    return model_points @ rotation_z(yaw).T + np.array([x, y, 0.0])


def planar_poses_to_deck(model_points: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """(n, 3) model points under each of (H, 3) poses (x m, y m, yaw rad) → (H, n, 3) deck points
    (:func:`planar_pose_to_deck` for many poses at once)."""
    model_points, poses = np.asarray(model_points, dtype=float), np.asarray(poses, dtype=float).reshape(-1, 3)
    c, s = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
    points = np.empty((len(poses), len(model_points), 3))
    points[..., 0] = c * model_points[:, 0] - s * model_points[:, 1] + poses[:, 0:1]
    points[..., 1] = s * model_points[:, 0] + c * model_points[:, 1] + poses[:, 1:2]
    points[..., 2] = model_points[:, 2]
    return points


def validate_model_points(model_points: np.ndarray, observations: list[KeypointObservation]) -> np.ndarray:
    """(k, 3) float model points; ValueError when the shape does not match the observations."""
    model_points = np.asarray(model_points, dtype=float)
    if model_points.ndim != 2 or model_points.shape[1] != 3:
        raise ValueError(f"model_points must be (k, 3), got {model_points.shape}")
    for observation in observations:
        if not isinstance(observation, KeypointObservation):
            raise ValueError(f"expected KeypointObservation, got {type(observation).__name__}")
        if len(observation.pixels) != len(model_points):
            raise ValueError(
                f"observation of camera {observation.camera.name!r} has {len(observation.pixels)} "
                f"keypoints, the model {len(model_points)}"
            )
    return model_points


def align_rigid(
    source: np.ndarray, target: np.ndarray, weights: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Umeyama/Kabsch: the rotation R (d, d) and translation t (d,) minimizing Σ wᵢ‖R·srcᵢ + t − dstᵢ‖².

    source, target: (n, d) corresponding points (d = 2 or 3), weights (n,) >= 0. Closed form by
    NumPy's SVD of the weighted cross-covariance (Umeyama 1991, without scale), with the sign fix
    that keeps det R = +1 (no reflection).

    >>> R, t = align_rigid(np.array([[0.0, 0], [1, 0]]), np.array([[2.0, 3], [2, 4]]))
    >>> np.round(R, 6).tolist(), np.round(t, 6).tolist()
    ([[0.0, -1.0], [1.0, 0.0]], [2.0, 3.0])
    """
    source = np.asarray(source, dtype=float)
    target = np.asarray(target, dtype=float)
    w = np.ones(len(source)) if weights is None else np.asarray(weights, dtype=float)
    w = w / w.sum()
    mean_source = w @ source
    mean_target = w @ target
    cross = (target - mean_target).T @ ((source - mean_source) * w[:, None])
    U, _, Vt = np.linalg.svd(cross)
    sign = np.ones(source.shape[1])
    sign[-1] = np.sign(np.linalg.det(U @ Vt)) or 1.0
    R = (U * sign) @ Vt
    return R, mean_target - R @ mean_source


@dataclass
class ObservationRows:
    """All used keypoint rows of several observations stacked, with each row's camera.

    n rows: R (n, 3, 3), t (n, 3), K (n, 3, 3), dist (n, 5) of the row's camera; pixels (n, 2);
    weights (n,); keypoint (n,) model keypoint index; observation (n,) index into the observations.
    """

    R: np.ndarray
    t: np.ndarray
    K: np.ndarray
    dist: np.ndarray
    pixels: np.ndarray
    weights: np.ndarray
    keypoint: np.ndarray
    observation: np.ndarray

    @classmethod
    def stack(cls, observations: list[KeypointObservation]) -> ObservationRows:
        parts: dict[str, list[np.ndarray]] = {name: [] for name in cls.__dataclass_fields__}
        for index, observation in enumerate(observations):
            used = np.flatnonzero(observation.used)
            n = len(used)
            camera = observation.camera
            parts["R"].append(np.broadcast_to(camera.R, (n, 3, 3)))
            parts["t"].append(np.broadcast_to(camera.t, (n, 3)))
            parts["K"].append(np.broadcast_to(camera.K, (n, 3, 3)))
            parts["dist"].append(np.broadcast_to(camera.dist, (n, 5)))
            parts["pixels"].append(observation.pixels[used])
            parts["weights"].append(observation.weights[used])
            parts["keypoint"].append(used)
            parts["observation"].append(np.full(n, index))
        shapes = {"R": (0, 3, 3), "t": (0, 3), "K": (0, 3, 3), "dist": (0, 5), "pixels": (0, 2)}
        return cls(
            **{
                name: np.concatenate(arrays) if arrays else np.zeros(shapes.get(name, (0,)))
                for name, arrays in parts.items()
            }
        )

    def __len__(self) -> int:
        return len(self.pixels)

    def take(self, index: np.ndarray) -> ObservationRows:
        """The rows at ``index`` (an int array; may repeat rows, e.g. once per hypothesis)."""
        return ObservationRows(**{name: getattr(self, name)[index] for name in self.__dataclass_fields__})

    def inlier_masks(self, observations: list[KeypointObservation], inlier: np.ndarray) -> list[np.ndarray]:
        """Per observation (k,) bool masks from an (n,) bool over the rows."""
        masks = [np.zeros(len(o.pixels), dtype=bool) for o in observations]
        for row in np.flatnonzero(inlier):
            masks[self.observation[row]][self.keypoint[row]] = True
        return masks


def project_rows(
    rows: ObservationRows, points_deck: np.ndarray, with_jacobian: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Project row i's deck point into row i's camera, with the Jacobian.

    points_deck: (n, 3), or (h, n, 3) for h poses at once (then ``with_jacobian`` must be False).
    Returns pixels (..., n, 2), depth (..., n) metres and d pixel / d X_deck (n, 2, 3) (None unless
    ``with_jacobian``). The camera model is SPEC 1's (OpenCV's k1, k2, p1, p2, k3 distortion, skew
    applied as K·x), vectorized over rows of different cameras; the Jacobian is the chain
    K · d(distort)/d(x/z, y/z) · d(x/z, y/z)/dX_cam · R.
    """
    cam = np.einsum("nij,...nj->...ni", rows.R, points_deck) + rows.t
    z = cam[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_z = 1.0 / z
    xn, yn = cam[..., 0] * inv_z, cam[..., 1] * inv_z
    k1, k2, p1, p2, k3 = rows.dist.T
    r2 = xn * xn + yn * yn
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    d_radial = k1 + r2 * (2 * k2 + 3 * k3 * r2)  # d radial / d r2
    xd = xn * radial + 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)
    yd = yn * radial + p1 * (r2 + 2 * yn * yn) + 2 * p2 * xn * yn
    fx, skew, cx = rows.K[:, 0, 0], rows.K[:, 0, 1], rows.K[:, 0, 2]
    fy, cy = rows.K[:, 1, 1], rows.K[:, 1, 2]
    pixels = np.stack([fx * xd + skew * yd + cx, fy * yd + cy], axis=-1)
    if not with_jacobian:
        return pixels, z, None
    if points_deck.ndim != 2:
        raise ValueError("project_rows: the Jacobian needs (n, 3) points")

    cross = 2 * xn * yn * d_radial + 2 * p1 * xn + 2 * p2 * yn
    d_distort = np.empty((len(z), 2, 2))  # d(xd, yd) / d(xn, yn)
    d_distort[:, 0, 0] = radial + 2 * xn * xn * d_radial + 2 * p1 * yn + 6 * p2 * xn
    d_distort[:, 0, 1] = cross
    d_distort[:, 1, 0] = cross
    d_distort[:, 1, 1] = radial + 2 * yn * yn * d_radial + 6 * p1 * yn + 2 * p2 * xn
    d_normalized = np.zeros((len(z), 2, 3))  # d(xn, yn) / dX_cam
    d_normalized[:, 0, 0] = inv_z
    d_normalized[:, 1, 1] = inv_z
    d_normalized[:, 0, 2] = -xn * inv_z
    d_normalized[:, 1, 2] = -yn * inv_z
    jacobian = rows.K[:, :2, :2] @ d_distort @ d_normalized @ rows.R
    return pixels, z, jacobian


def covariance_from_jacobian(jacobian: np.ndarray, residuals: np.ndarray) -> np.ndarray:
    """Gauss–Newton covariance σ²·(JᵀJ)⁻¹ of the parameters.

    jacobian: (m, p) of the (weighted) residuals at the optimum, residuals: (m,) the same residuals
    (inliers only); σ² = Σ r² / (m − p). Returns (p, p), NaN when JᵀJ is singular or m <= p.
    """
    m, p = jacobian.shape
    if m <= p:
        return np.full((p, p), np.nan)
    sigma2 = float(residuals @ residuals) / (m - p)
    try:
        information_inverse = np.linalg.inv(jacobian.T @ jacobian)
    except np.linalg.LinAlgError:
        return np.full((p, p), np.nan)
    covariance = sigma2 * information_inverse
    return 0.5 * (covariance + covariance.T)


def observe_keypoints(
    cameras: list[Camera],
    model_points: np.ndarray,
    x: float,
    y: float,
    yaw: float,
    *,
    noise_px: float = 0.0,
    rng: np.random.Generator | None = None,
    min_visible: int = 1,
) -> list[KeypointObservation]:
    """Synthetic keypoints of a level aircraft at (x m, y m, yaw rad): the forward model of the solvers.

    Projects the (k, 3) model keypoints into every camera (:func:`project_points`); keypoints in the
    image and in front of the camera get weight 1 and Gaussian pixel noise of σ = ``noise_px``, the
    others weight 0 and NaN pixels. Cameras seeing fewer than ``min_visible`` keypoints are left out.
    No self-occlusion: this is geometry, not rendering.
    """
    rng = np.random.default_rng() if rng is None and noise_px > 0 else rng
    points_deck = planar_pose_to_deck(np.asarray(model_points, dtype=float), x, y, yaw)
    observations = []
    for camera in cameras:
        pixels, depth = project_points(camera, points_deck)
        visible = in_image(camera, pixels, depth)
        if visible.sum() < max(min_visible, 1):
            continue
        if noise_px > 0:
            pixels = pixels + rng.normal(0.0, noise_px, pixels.shape)
        pixels[~visible] = np.nan
        observations.append(KeypointObservation(camera, pixels, visible.astype(float)))
    return observations
