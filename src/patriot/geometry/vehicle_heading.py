"""A vehicle's heading axis from its boxes in one or more cameras.

A vehicle is a rigid body of known shape: ``model_points`` (n, 3), metres in its model frame
(origin at the centre of its footprint on the deck, +x to its front, +z up), e.g. the corners of
its cuboid (:func:`patriot.geometry.ground_point.cuboid_corners` at the origin) or the convex hull
of its mesh (:func:`patriot.pipelines.vehicle_heading.vehicle_hull`: a box is the extent of the
projected hull, so the hull's box is the mesh's). Standing at deck point (x, y) with its front
toward ``yaw``, its projected bounding box in a camera is a function of (x, y, yaw); the fit
(:func:`fit_vehicle_views`) finds the (x, y, yaw) whose boxes best meet the seen edges of every
camera's box at once (scipy's ``least_squares``, Levenberg–Marquardt):

    minimise  Σ_cameras Σ_seen edges ((box_c(x, y, yaw) − b_c)_e / σ_c)²

A box's edges are each set by one extreme point of the body, which changes with the heading, so
the cost has kinks and several minima in yaw; a descent from a few starts can stop at the wrong
one: at 0.5 px edges a minimum is ten degrees wide, and the next one a few tens of degrees away.
The fit first takes the cost's profile over the heading (the best (x, y) at each of
:data:`PROFILE_STEP_DEG`-spaced headings over the full turn, from the start position: a mesh's
hull is not quite the same turned by 180°; a few Gauss–Newton steps for every heading at once,
in NumPy), then refines the :data:`REFINED_MINIMA` lowest local minima of the profile in
(x, y, yaw) and keeps the best.

What a box leaves unknown:

- a cuboid is the same turned by 180° (and a vehicle nearly so), so only the heading's **axis** is measured (yaw modulo
  180°, reported in (−90°, 90°]); which end is the front is for the tracker to say from the
  motion (:mod:`patriot.tracking.vehicle_front`);
- one camera's box is nearly the same for a cuboid and its mirror image about the viewing ray, so
  a single view often has two minima of nearly equal cost; a second camera from another side tells
  them apart. The fit keeps the best cost of a minimum whose axis is more than
  ``rival_separation_deg`` away (``rival_cost``): an axis is called known
  (:meth:`CuboidFit.axis_known`) when that rival costs at least ``min_rival_gap`` more (a
  likelihood ratio: costs are χ² in the edges' σ) and the axis's own σ is within
  ``max_axis_sigma_deg``.

Boxes are [x0, y0, x1, y1] in pixels (SPEC 1), positions in deck metres, yaw in radians inside code.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from patriot.geometry.camera import Camera, project_points
from patriot.geometry.ground_point import BoxEnds, ends_inside_image

#: The spacing of the cost's profile over the heading, degrees: finer than a minimum's width
#: (about 10° for a tractor's box edges at 0.5 px) so that a step lands in every minimum's basin.
PROFILE_STEP_DEG = 3.0
#: How many of the profile's lowest local minima are refined in (x, y, yaw).
REFINED_MINIMA = 4
#: Gauss–Newton steps of the profile's positions (a box moves about linearly with the position
#: over the start's error of tenths of a metre, so a few steps converge).
PROFILE_STEPS = 4


@dataclass(frozen=True)
class CuboidView:
    """One camera's box of a vehicle: ``box`` (4,) px, the ``ends`` it shows (None: the edges
    inside the image) and its edges' σ in pixels."""

    camera: Camera
    box: np.ndarray
    ends: BoxEnds | None = None
    edge_sigma_px: float = 1.0

    def seen(self) -> np.ndarray:
        """(4,) bool: the edges that show the vehicle's own extent."""
        return (self.ends or ends_inside_image(self.box, self.camera)).as_array()


@dataclass(frozen=True)
class CuboidFit:
    """The best cuboid pose of a vehicle's views.

    ``xy`` (2,) m; ``axis_rad`` the heading modulo π in (−π/2, π/2]; ``covariance`` (3, 3) of
    (x [m], y [m], yaw [rad]) from the Jacobian (σ-scaled residuals: (JᵀJ)⁻¹); ``cost`` the
    minimum's χ² (Σ squared σ-scaled residuals) over ``edges`` seen edges in ``views`` cameras;
    ``rival_cost`` / ``rival_axis_rad`` the best minimum whose axis is more than the rival
    separation away (inf / nan when none)."""

    xy: np.ndarray
    axis_rad: float
    covariance: np.ndarray
    cost: float
    edges: int
    views: int
    rival_cost: float
    rival_axis_rad: float

    @property
    def axis_sigma_deg(self) -> float:
        """1σ of the heading axis, degrees (inf when the Jacobian leaves it free)."""
        variance = float(self.covariance[2, 2])
        return math.degrees(math.sqrt(variance)) if math.isfinite(variance) and variance >= 0 else math.inf

    @property
    def rival_gap(self) -> float:
        """How much more the best rival axis costs (χ² units; inf with no rival)."""
        return self.rival_cost - self.cost

    def axis_known(self, max_axis_sigma_deg: float, min_rival_gap: float) -> bool:
        """Whether the boxes tell the axis: its σ within ``max_axis_sigma_deg`` and no rival axis
        within ``min_rival_gap`` of the best cost (module docstring)."""
        return self.axis_sigma_deg <= max_axis_sigma_deg and self.rival_gap >= min_rival_gap


def wrap_axis(yaw_rad: float) -> float:
    """A heading modulo π, in (−π/2, π/2]."""
    axis = math.remainder(yaw_rad, math.pi)  # [−π/2, π/2]
    return math.pi / 2 if axis <= -math.pi / 2 else axis


def axis_difference(a_rad: float, b_rad: float) -> float:
    """|a − b| between two axes (modulo π), in [0, π/2]."""
    return abs(math.remainder(a_rad - b_rad, math.pi))


def model_box(camera: Camera, x: float, y: float, yaw_rad: float, model_points: np.ndarray) -> np.ndarray:
    """The image box [x0, y0, x1, y1] px of (n, 3) model points standing at (x, y) facing
    ``yaw_rad`` (NaN when a point is behind the camera)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    pixels, depth = project_points(camera, model_points @ rotation.T + np.array([x, y, 0.0]))
    if np.any(depth <= 0):
        return np.full(4, np.nan)
    return np.concatenate([pixels.min(axis=0), pixels.max(axis=0)])


def _rotated(model_points: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """(m, n, 3) the model points turned to each of (m,) headings."""
    c, s = np.cos(yaws)[:, None], np.sin(yaws)[:, None]
    x, y, z = model_points[:, 0], model_points[:, 1], model_points[:, 2]
    return np.stack([c * x - s * y, s * x + c * y, np.broadcast_to(z, c.shape[:1] + z.shape)], axis=2)


def _profile_residuals(
    views: Sequence[CuboidView], seen: list[np.ndarray], turned: np.ndarray, xy: np.ndarray
) -> np.ndarray:
    """(m, k) σ-scaled residuals of the k seen edges for the m turned bodies standing at (m, 2) xy
    (1e3 where a point is behind a camera)."""
    m, n, _ = turned.shape
    points = turned + np.concatenate([xy, np.zeros((m, 1))], axis=1)[:, None, :]
    parts = []
    for view, mask in zip(views, seen, strict=True):
        pixels, depth = project_points(view.camera, points.reshape(-1, 3))
        pixels = pixels.reshape(m, n, 2)
        boxes = np.concatenate([pixels.min(axis=1), pixels.max(axis=1)], axis=1)
        residual = (boxes - np.asarray(view.box, dtype=float))[:, mask] / view.edge_sigma_px
        behind = np.any(depth.reshape(m, n) <= 0, axis=1)
        residual[behind] = 1e3
        parts.append(residual)
    return np.concatenate(parts, axis=1)


def _profile(
    views: Sequence[CuboidView],
    seen: list[np.ndarray],
    model_points: np.ndarray,
    yaws: np.ndarray,
    start: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """((m,) cost, (m, 2) xy): the best position at each heading by Gauss–Newton from ``start``."""
    turned = _rotated(model_points, yaws)
    xy = np.tile(start, (len(yaws), 1))
    step = 1e-3  # m, the forward difference of the Jacobian
    for _ in range(PROFILE_STEPS):
        r0 = _profile_residuals(views, seen, turned, xy)
        jacobian = np.stack(
            [
                (_profile_residuals(views, seen, turned, xy + step * np.eye(2)[axis]) - r0) / step
                for axis in (0, 1)
            ],
            axis=2,
        )  # (m, k, 2)
        normal = np.einsum("mki,mkj->mij", jacobian, jacobian) + 1e-9 * np.eye(2)
        gradient = np.einsum("mki,mk->mi", jacobian, r0)
        delta = -np.linalg.solve(normal, gradient[..., None])[..., 0]
        length = np.linalg.norm(delta, axis=1, keepdims=True)
        xy = xy + delta * np.minimum(1.0, 1.0 / np.maximum(length, 1e-12))  # at most 1 m a step
    r = _profile_residuals(views, seen, turned, xy)
    return np.einsum("mk,mk->m", r, r), xy


def fit_vehicle_views(
    views: Sequence[CuboidView],
    model_points: np.ndarray,
    start_xy: np.ndarray,
    *,
    rival_separation_deg: float = 10.0,
) -> CuboidFit | None:
    """The pose of the body ``model_points`` (n, 3) m that best meets every view's seen edges,
    from ``start_xy`` (2,) m and each of :data:`YAW_STARTS` (module docstring). None with fewer
    than three seen edges in all, or no start whose body is in front of every camera."""
    model_points = np.asarray(model_points, dtype=float).reshape(-1, 3)
    seen = [view.seen() for view in views]
    count = int(sum(int(s.sum()) for s in seen))
    if count < 3:
        return None

    def residuals(params: np.ndarray) -> np.ndarray:
        parts = []
        for view, mask in zip(views, seen, strict=True):
            projected = model_box(view.camera, params[0], params[1], params[2], model_points)
            if not np.all(np.isfinite(projected)):
                return np.full(count, 1e3)
            parts.append((projected - np.asarray(view.box, dtype=float))[mask] / view.edge_sigma_px)
        return np.concatenate(parts)

    start = np.asarray(start_xy, dtype=float).reshape(2)
    yaws = np.radians(np.arange(0.0, 360.0, PROFILE_STEP_DEG))
    costs, positions = _profile(views, seen, model_points, yaws, start)
    local = [
        i for i in range(len(costs)) if costs[i] <= costs[i - 1] and costs[i] <= costs[(i + 1) % len(costs)]
    ]
    minima = []
    for i in sorted(local, key=lambda i: costs[i])[:REFINED_MINIMA]:
        first = np.array([positions[i][0], positions[i][1], yaws[i]])
        fit = least_squares(residuals, first, x_scale=np.array([1.0, 1.0, 0.5]), method="lm")
        minima.append((2.0 * float(fit.cost), fit))  # scipy's cost is half the sum of squares
    cost, best = min(minima, key=lambda item: item[0])
    if cost >= count * 1e6:  # every start behind a camera
        return None
    axis = wrap_axis(float(best.x[2]))
    separation = math.radians(rival_separation_deg)
    rivals = [
        (c, wrap_axis(float(f.x[2]))) for c, f in minima if axis_difference(float(f.x[2]), axis) > separation
    ]
    rivals += [
        (c, wrap_axis(float(y)))
        for c, y in zip(costs, yaws, strict=True)
        if axis_difference(float(y), axis) > separation
    ]
    rival_cost, rival_axis = min(rivals, default=(math.inf, math.nan))
    information = best.jac.T @ best.jac
    covariance = np.linalg.pinv(information)
    if np.linalg.matrix_rank(information) < 3:
        covariance[2, :] = covariance[:, 2] = 0.0
        covariance[2, 2] = math.inf
    return CuboidFit(
        xy=best.x[:2].copy(),
        axis_rad=axis,
        covariance=0.5 * (covariance + covariance.T),
        cost=cost,
        edges=count,
        views=len(views),
        rival_cost=float(rival_cost),
        rival_axis_rad=float(rival_axis),
    )
