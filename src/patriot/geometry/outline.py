"""Fit an aircraft's deck pose (x, y, yaw) to the image edges along its projected outline.

Keypoints give an aircraft's pose from 17 points; its outline in the image is hundreds of pixels
long, and all of them pin the pose down. This is the "moving edges" scheme of model-based
tracking (Harris's RAPiD; Drummond & Cipolla, "Real-time visual tracking of complex structures",
2002), on the deck's three degrees of freedom:

1. At the current pose, project the model: its silhouette mask (filled triangles) and its sample
   points on mesh edges; keep the points on the silhouette's boundary (one per pixel), with the
   outward normal of the blurred mask.
2. Each point searches ±``search_px`` along its normal for the strongest image gradient across the
   normal (sub-pixel by a parabola through the peak); weak peaks and peaks at the search's ends are
   dropped.
3. Solve for the pose that puts each point on the line through its edge across the normal
   (point-to-line distances, a robust soft-L1 loss, SciPy's ``least_squares``) over every camera.

Repeat with a shrinking search range. Coordinates are OpenCV's (pixel centres at integers, SPEC 1).

A real airframe is not its type's model: its length and span can be a few percent off. With a
:class:`ScalePrior` the fit also moves the model's length scale (model x) and span scale (model
y), both about the model origin, as nuisance parameters of the same least squares: the model's
points are scaled before they are posed, each pass's silhouette is drawn from the scaled mesh, and
a Gaussian prior N(1, σ²) on each scale enters as one more residual row, so an airframe whose
outline does not pin a scale stays at the model's. The pose's covariance is then the marginal
over the scales (the (x, y, yaw) block of the five parameters' covariance), wider where a scale
trades against the position or the heading.
Nothing here knows where the model came from: :mod:`patriot.pipelines.outline` builds it from the
renderer's meshes and decides when to trust the answer.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numba
import numpy as np
from scipy.ndimage import map_coordinates
from scipy.optimize import least_squares

from patriot.geometry.camera import Camera, project_points
from patriot.geometry.pose import covariance_from_jacobian, planar_pose_to_deck


@dataclass(frozen=True)
class OutlineModel:
    """An aircraft's shape in its model frame (SPEC 1), metres.

    triangles: (n, 3, 3) the mesh's triangles; edge_points: (m, 3) points along every mesh edge
    (where a silhouette can run)."""

    triangles: np.ndarray
    edge_points: np.ndarray


@dataclass(frozen=True)
class ScalePrior:
    """Fit the model's length and span scales with the pose (module doc), each with the Gaussian
    prior N(1, ``sigma``²). ``weight_px``: the residual (px) a one-σ departure of a scale counts
    as beside the point-to-edge distances, i.e. the σ of one point's distance times the square
    root of the number of neighbouring points whose errors are as one (the prior row must weigh
    as one independent measurement against correlated ones)."""

    sigma: float
    weight_px: float

    def __post_init__(self) -> None:
        if not (self.sigma > 0 and self.weight_px > 0):
            raise ValueError(f"scale prior sigma and weight_px must be above 0, got {self}")


def scaled_model(model: OutlineModel, length_scale: float, span_scale: float) -> OutlineModel:
    """``model`` with its x multiplied by ``length_scale`` and y by ``span_scale`` (about the
    model origin)."""
    factors = np.array([length_scale, span_scale, 1.0])
    return OutlineModel(model.triangles * factors, model.edge_points * factors)


@dataclass(frozen=True)
class EdgeGradients:
    """One camera image's smoothed intensity gradient: gx, gy (H, W) float32, grey levels per px."""

    gx: np.ndarray
    gy: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.gx.shape


@dataclass(frozen=True)
class OutlineView:
    """One camera's look at one aircraft: the camera, its image gradients and the (H, W) bool mask
    of pixels where the outline must not be matched (nearer assets covering it), or None."""

    camera: Camera
    gradients: EdgeGradients
    blocked: np.ndarray | None = None


@dataclass(frozen=True)
class EdgeMatches:
    """One view's outline points and the image edges they found.

    points_model: (k, 3) model-frame points; targets: (k, 2) px, the edge each found; normals:
    (k, 2) unit outward normals along which they searched."""

    camera: Camera
    points_model: np.ndarray
    targets: np.ndarray
    normals: np.ndarray
    searched: int  # outline points searched (found an edge or not)


@dataclass(frozen=True)
class OutlineFit:
    """The fitted pose: x, y metres, yaw radians; covariance (3, 3) of (x, y, yaw) (σ²·(JᵀJ)⁻¹ of
    the final inliers); matches per view; rms_px: RMS point-to-edge distance of the inliers;
    inliers: the final outline points within ``inlier_px`` of their edge, inlier_fraction: their
    share of the outline points searched; median_px: the median point-to-edge distance over all the
    matched points (inliers or not), the shape check's measure. With a :class:`ScalePrior`:
    length_scale, span_scale, the model's fitted scales, scale_covariance their (2, 2)
    covariance, and covariance the pose's marginal over them."""

    x: float
    y: float
    yaw: float
    covariance: np.ndarray
    matches: list[EdgeMatches]
    rms_px: float
    inlier_fraction: float
    inliers: int
    median_px: float = 0.0  # median point-to-edge distance over all matched outline points
    length_scale: float = 1.0  # the model's fitted length (x) scale; 1 where no ScalePrior
    span_scale: float = 1.0  # the model's fitted span (y) scale; 1 where no ScalePrior
    scale_covariance: np.ndarray | None = None  # (2, 2) of (length, span) scale; None: not fitted

    @property
    def points(self) -> int:
        return sum(len(m.points_model) for m in self.matches)


def edge_gradients(image_bgr: np.ndarray, blur_sigma_px: float = 0.8) -> EdgeGradients:
    """(H, W, 3) uint8 BGR image → its Gaussian-smoothed Sobel gradient (grey levels per pixel)."""
    grey = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY).astype(np.float32)
    grey = cv2.GaussianBlur(grey, (0, 0), blur_sigma_px)
    # the 3×3 Sobel kernel's weights sum to 8 each side: scaled inside the filter (a power of two,
    # so the same floats as dividing after) rather than by two more passes over the frame
    return EdgeGradients(
        cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3, scale=0.125),
        cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3, scale=0.125),
    )


def mesh_edge_points(triangles: np.ndarray, spacing_m: float = 0.15) -> np.ndarray:
    """(n, 3, 3) triangles → (m, 3) points every ``spacing_m`` (or closer) along each distinct edge."""
    corners = np.asarray(triangles, dtype=float).reshape(-1, 3, 3)
    starts = corners.reshape(-1, 3)
    ends = corners[:, [1, 2, 0]].reshape(-1, 3)
    keys = np.round(np.concatenate([np.minimum(starts, ends), np.maximum(starts, ends)], axis=1), 4)
    _, first = np.unique(keys, axis=0, return_index=True)
    starts, ends = starts[first], ends[first]
    counts = np.maximum(2, np.ceil(np.linalg.norm(ends - starts, axis=1) / spacing_m).astype(int) + 1)
    which = np.repeat(np.arange(len(starts)), counts)
    within = np.arange(len(which)) - np.repeat(np.cumsum(counts) - counts, counts)
    fraction = within / (counts[which] - 1)
    points = starts[which] + fraction[:, None] * (ends[which] - starts[which])
    return np.unique(np.round(points, 4), axis=0)


def silhouette_mask(
    triangles_deck: np.ndarray, camera: Camera, shape: tuple[int, int], origin: tuple[int, int] = (0, 0)
) -> np.ndarray:
    """(n, 3, 3) deck-frame triangles → (H, W) uint8 mask (255 inside) of their projection onto the
    image region of ``shape`` whose top-left pixel is ``origin`` (x, y). Triangles with a corner
    behind the camera are skipped."""
    pixels, depth = project_points(camera, np.asarray(triangles_deck).reshape(-1, 3))
    in_front = (depth.reshape(-1, 3) > 0).all(axis=1)
    corners = pixels.reshape(-1, 3, 2)[in_front] - np.asarray(origin, dtype=float)
    mask = np.zeros(shape, np.uint8)
    _fill_triangles(mask, np.ascontiguousarray(corners, dtype=np.float64))
    return mask


@numba.njit(cache=True, nogil=True)  # no Python objects: threads may fill masks side by side
def _fill_triangles(mask: np.ndarray, corners: np.ndarray) -> None:  # pragma: no cover (compiled)
    """Set to 255 every pixel of ``mask`` (H, W) that one of the triangles (n, 3, 2) (pixel
    coordinates) touches: conservative rasterisation, each edge pushed out by half a pixel's
    extent across it, so parts thinner than a pixel (a fin seen edge-on) keep their outline; like
    OpenCV's ``fillConvexPoly``, whose one call per triangle (its ``fillPoly`` XORs overlapping
    polygons) cost ≈ 3 µs each: 1.4 s of a 20-frame run against a few ms here."""
    height, width = mask.shape
    for i in range(corners.shape[0]):
        ax, ay = corners[i, 0, 0], corners[i, 0, 1]
        bx, by = corners[i, 1, 0], corners[i, 1, 1]
        cx, cy = corners[i, 2, 0], corners[i, 2, 1]
        area = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
        if area == 0.0:
            continue
        sign = 1.0 if area > 0.0 else -1.0
        # edge functions, positive inside, each with its half-pixel allowance
        slack0 = 0.5 * (abs(bx - ax) + abs(by - ay))
        slack1 = 0.5 * (abs(cx - bx) + abs(cy - by))
        slack2 = 0.5 * (abs(ax - cx) + abs(ay - cy))
        x0 = max(int(np.floor(min(ax, bx, cx))), 0)
        x1 = min(int(np.ceil(max(ax, bx, cx))), width - 1)
        y0 = max(int(np.floor(min(ay, by, cy))), 0)
        y1 = min(int(np.ceil(max(ay, by, cy))), height - 1)
        for y in range(y0, y1 + 1):
            for x in range(x0, x1 + 1):
                w0 = sign * ((bx - ax) * (y - ay) - (x - ax) * (by - ay))
                w1 = sign * ((cx - bx) * (y - by) - (x - bx) * (cy - by))
                w2 = sign * ((ax - cx) * (y - cy) - (x - cx) * (ay - cy))
                if w0 >= -slack0 and w1 >= -slack1 and w2 >= -slack2:
                    mask[y, x] = 255


def sample_bilinear(image: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """(H, W) image at (n, 2) pixel positions (x, y), bilinear, edges clamped → (n,)."""
    return map_coordinates(image, [pixels[:, 1], pixels[:, 0]], order=1, mode="nearest")


def _region(pixels: np.ndarray, shape: tuple[int, int], margin: int) -> tuple[int, int, int, int] | None:
    """The image region (x0, y0, x1, y1), end exclusive, around (n, 2) pixels grown by ``margin``."""
    if not len(pixels) or not np.all(np.isfinite(pixels)):
        return None
    height, width = shape
    x0, y0 = np.maximum(np.floor(pixels.min(axis=0)).astype(int) - margin, 0)
    x1, y1 = np.minimum(np.ceil(pixels.max(axis=0)).astype(int) + margin + 1, [width, height])
    return (int(x0), int(y0), int(x1), int(y1)) if x1 > x0 and y1 > y0 else None


def outline_points(
    model: OutlineModel,
    pose: tuple[float, float, float],
    camera: Camera,
    shape: tuple[int, int],
    blocked: np.ndarray | None = None,
    border_px: int = 8,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The model's outline in one camera at ``pose`` (x m, y m, yaw rad): model-frame points
    (k, 3), their pixels (k, 2) and unit outward normals (k, 2), one point per pixel, none within
    ``border_px`` of the image edge or on ``blocked`` (H, W) pixels. Works in the region around
    the projected model only."""
    empty = (np.zeros((0, 3)), np.zeros((0, 2)), np.zeros((0, 2)))
    triangles = planar_pose_to_deck(model.triangles.reshape(-1, 3), *pose)
    corner_pixels, corner_depth = project_points(camera, triangles)
    region = _region(corner_pixels[corner_depth > 0], shape, margin=4)
    if region is None:
        return empty
    x0, y0, x1, y1 = region
    mask = silhouette_mask(triangles, camera, (y1 - y0, x1 - x0), origin=(x0, y0))
    kernel = np.ones((3, 3), np.uint8)
    band = cv2.dilate(mask, kernel) > cv2.erode(mask, kernel)
    if blocked is not None:
        band &= ~blocked[y0:y1, x0:x1]
    pixels, depth = project_points(camera, planar_pose_to_deck(model.edge_points, *pose))
    height, width = shape
    keep = (
        (depth > 0)
        & (pixels[:, 0] >= max(border_px, x0))
        & (pixels[:, 0] < min(width - 1 - border_px, x1 - 1))
        & (pixels[:, 1] >= max(border_px, y0))
        & (pixels[:, 1] < min(height - 1 - border_px, y1 - 1))
    )
    rows = np.flatnonzero(keep)
    nearest = np.round(pixels[rows]).astype(int)
    rows = rows[band[nearest[:, 1] - y0, nearest[:, 0] - x0]]
    if not len(rows):
        return empty
    _, one_per_pixel = np.unique(np.round(pixels[rows]).astype(int), axis=0, return_index=True)
    rows = rows[np.sort(one_per_pixel)]
    blurred = cv2.GaussianBlur(mask.astype(np.float32) / 255.0, (0, 0), 1.5)
    local = pixels[rows] - [x0, y0]
    outward = -np.stack(
        [
            sample_bilinear(cv2.Sobel(blurred, cv2.CV_32F, 1, 0), local),
            sample_bilinear(cv2.Sobel(blurred, cv2.CV_32F, 0, 1), local),
        ],
        axis=1,
    )
    length = np.linalg.norm(outward, axis=1)
    good = length > 1e-3
    return model.edge_points[rows[good]], pixels[rows[good]], outward[good] / length[good, None]


def search_edges(
    gradients: EdgeGradients,
    pixels: np.ndarray,
    normals: np.ndarray,
    search_px: float,
    min_edge: float,
    step_px: float = 0.5,
) -> tuple[np.ndarray, np.ndarray]:
    """Search each point (n, 2) along its normal (n, 2) for the strongest gradient across it →
    (signed offsets along the normal (n,) px, found (n,) bool). Found: the peak is inside the range
    and at least ``min_edge`` grey levels per pixel."""
    offsets = np.arange(-search_px, search_px + 1e-9, step_px)
    profile = _across_gradient(
        gradients, pixels[:, None, :] + offsets[None, :, None] * normals[:, None, :], normals
    )
    peak = profile.argmax(axis=1)
    rows = np.arange(len(pixels))
    found = (peak > 0) & (peak < len(offsets) - 1) & (profile[rows, peak] >= min_edge)
    # sub-pixel: a parabola through the peak and its neighbours one pixel either side (the
    # gradient map's own spacing: between its pixels, bilinear sampling is linear and hides the peak)
    coarse = offsets[peak]
    at = pixels + coarse[:, None] * normals
    sides = _across_gradient(
        gradients, at[:, None, :] + np.array([-1.0, 0.0, 1.0])[None, :, None] * normals[:, None, :], normals
    )
    left, middle, right = sides[:, 0], sides[:, 1], sides[:, 2]
    curvature = left - 2 * middle + right
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(curvature < -1e-6, 0.5 * (left - right) / curvature, 0.0)
    return coarse + np.clip(vertex, -step_px, step_px), found


def _across_gradient(gradients: EdgeGradients, samples: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """|∇I · n| at samples (n, s, 2) px for normals (n, 2) → (n, s)."""
    flat = samples.reshape(-1, 2)
    across = np.repeat(normals, samples.shape[1], axis=0)
    values = (
        sample_bilinear(gradients.gx, flat) * across[:, 0]
        + sample_bilinear(gradients.gy, flat) * across[:, 1]
    )
    return np.abs(values).reshape(samples.shape[:2])


def _posed_points(match: EdgeMatches, params: np.ndarray) -> np.ndarray:
    """(k, 2) pixels of a view's matched model points at ``params`` (x, y, yaw[, length scale,
    span scale])."""
    points = match.points_model
    if len(params) > 3:
        points = points * np.array([params[3], params[4], 1.0])
    pixels, _ = project_points(match.camera, planar_pose_to_deck(points, *params[:3]))
    return pixels


def _residuals(params: np.ndarray, matches: list[EdgeMatches], prior: ScalePrior | None = None) -> np.ndarray:
    """Signed point-to-edge-line distances (px) of every match at ``params`` (x, y, yaw; with a
    ``prior`` also the length and span scales, whose two prior rows, px, come last)."""
    out = [np.sum((_posed_points(m, params) - m.targets) * m.normals, axis=1) for m in matches]
    if prior is not None:
        out.append(prior.weight_px * (params[3:5] - 1.0) / prior.sigma)
    return np.concatenate(out) if out else np.zeros(0)


def _jacobian(
    params: np.ndarray, matches: list[EdgeMatches], prior: ScalePrior | None = None, step: float = 1e-5
) -> np.ndarray:
    """(m, p) central-difference Jacobian of :func:`_residuals` (the residuals are smooth in the
    parameters)."""
    columns = []
    for i in range(len(params)):
        delta = np.zeros_like(params)
        delta[i] = step
        columns.append(
            (_residuals(params + delta, matches, prior) - _residuals(params - delta, matches, prior))
            / (2 * step)
        )
    return np.stack(columns, axis=1)


def _soft_l1_but_last(rows: int) -> Callable[[np.ndarray], np.ndarray]:
    """SciPy ``least_squares`` loss ρ(z) (value, first and second derivative, (3, m)): soft-L1 on
    every row but the last ``rows`` (the scale prior's: Gaussian, ρ(z) = z)."""

    def loss(z: np.ndarray) -> np.ndarray:
        out = np.empty((3, len(z)))
        root = np.sqrt(1.0 + z)
        out[0] = 2.0 * (root - 1.0)
        out[1] = 1.0 / root
        out[2] = -0.5 / root**3
        if rows:
            out[0, -rows:] = z[-rows:]
            out[1, -rows:] = 1.0
            out[2, -rows:] = 0.0
        return out

    return loss


def fit_outline(
    model: OutlineModel,
    start: tuple[float, float, float],
    views: list[OutlineView],
    *,
    search_px: tuple[float, ...] = (6.0, 4.0, 3.0, 2.0, 2.0),
    min_edge: float = 8.0,
    inlier_px: float = 1.0,
    scale_prior: ScalePrior | None = None,
) -> OutlineFit | None:
    """Move ``start`` (x m, y m, yaw rad) until the model's outline lies on the image edges in
    every view; one edge search and solve per entry of ``search_px``. With ``scale_prior`` the
    model's length and span scales are fitted too (module doc). None when no view has outline
    points that found an edge."""
    params = np.asarray(start, dtype=float)
    x_scale = [0.1, 0.1, math.radians(0.2)]
    if scale_prior is not None:
        params = np.concatenate([params, [1.0, 1.0]])
        x_scale += [0.01, 0.01]
    prior_rows = 0 if scale_prior is None else 2
    matches: list[EdgeMatches] = []
    for search in search_px:
        shape_model = model if scale_prior is None else scaled_model(model, params[3], params[4])
        unscale = np.array([1.0, 1.0, 1.0]) if scale_prior is None else np.array([params[3], params[4], 1.0])
        matches = []
        for view in views:
            points, pixels, normals = outline_points(
                shape_model, tuple(params[:3]), view.camera, view.gradients.shape, view.blocked
            )
            if not len(points):
                continue
            offsets, found = search_edges(view.gradients, pixels, normals, search, min_edge)
            matches.append(
                EdgeMatches(
                    view.camera,
                    points[found] / unscale,
                    pixels[found] + offsets[found, None] * normals[found],
                    normals[found],
                    len(points),
                )
            )
        if sum(len(m.points_model) for m in matches) < 4:
            return None
        solution = least_squares(
            _residuals,
            params,
            args=(matches, scale_prior),
            loss=_soft_l1_but_last(prior_rows) if prior_rows else "soft_l1",
            f_scale=inlier_px,
            x_scale=x_scale,
            diff_step=1e-4,
        )
        params = solution.x
    residuals = _residuals(params, matches, scale_prior)
    jacobian = _jacobian(params, matches, scale_prior)
    if prior_rows:
        residuals, prior_jacobian = residuals[:-prior_rows], jacobian[-prior_rows:]
        jacobian = jacobian[:-prior_rows]
    inliers = np.abs(residuals) <= inlier_px
    searched = sum(m.searched for m in matches)
    if inliers.sum() <= len(params):
        return None
    if prior_rows:
        full = _covariance_with_prior(jacobian[inliers], residuals[inliers], prior_jacobian)
        covariance, scale_covariance = full[:3, :3], full[3:, 3:]
    else:
        covariance, scale_covariance = covariance_from_jacobian(jacobian[inliers], residuals[inliers]), None
    return OutlineFit(
        x=float(params[0]),
        y=float(params[1]),
        yaw=float(params[2]),
        covariance=covariance,
        matches=matches,
        rms_px=float(np.sqrt(np.mean(residuals[inliers] ** 2))),
        inlier_fraction=float(inliers.sum() / max(searched, 1)),
        inliers=int(inliers.sum()),
        median_px=float(np.median(np.abs(residuals))),
        length_scale=float(params[3]) if prior_rows else 1.0,
        span_scale=float(params[4]) if prior_rows else 1.0,
        scale_covariance=scale_covariance,
    )


def view_inliers(fit: OutlineFit, inlier_px: float = 1.0) -> dict[str, tuple[int, int]]:
    """Per camera name of ``fit``'s matches: (its outline points within ``inlier_px`` of their
    edge at the fitted pose, its outline points searched): the share of each view's outline that
    the fit holds, which :attr:`OutlineFit.inlier_fraction` pools over the views."""
    params = np.array([fit.x, fit.y, fit.yaw])
    if fit.scale_covariance is not None:
        params = np.concatenate([params, [fit.length_scale, fit.span_scale]])
    out: dict[str, tuple[int, int]] = {}
    for match in fit.matches:
        residuals = np.sum((_posed_points(match, params) - match.targets) * match.normals, axis=1)
        inliers, searched = out.get(match.camera.name, (0, 0))
        out[match.camera.name] = (
            inliers + int(np.sum(np.abs(residuals) <= inlier_px)),
            searched + match.searched,
        )
    return out


def _covariance_with_prior(
    jacobian: np.ndarray, residuals: np.ndarray, prior_jacobian: np.ndarray
) -> np.ndarray:
    """(p, p) Gauss–Newton covariance σ²·(JᵀJ + JₚᵀJₚ)⁻¹ of the pose and scales: J (m, p) of the
    inlier point-to-edge distances, σ² their Σr²/(m − p), Jₚ (2, p) of the prior rows (px per
    unit of the parameters, so the prior adds its information in the distances' units). NaN where
    the information is singular."""
    m, p = jacobian.shape
    sigma2 = float(residuals @ residuals) / max(m - p, 1)
    information = jacobian.T @ jacobian + prior_jacobian.T @ prior_jacobian
    try:
        covariance = sigma2 * np.linalg.inv(information)
    except np.linalg.LinAlgError:
        return np.full((p, p), np.nan)
    return 0.5 * (covariance + covariance.T)
