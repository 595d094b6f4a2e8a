"""Where a person or a vehicle stands on the deck, from its box in one camera image.

**People** (:func:`place_upright`): an upright body of known height ``h`` stands at deck point
(x, y). The ray through the box's foot point (bottom centre) passes through (x, y, 0), the ray
through its head point (top centre) through (x, y, h). Each ray's perpendicular distance to its
3D point is linear in (x, y), so the position is a small weighted linear least-squares problem over
whichever of the two rays are seen (a box cut by the image border has lost that end):

    minimise  Σ_i w_i ‖(I − d_i d_iᵀ)(P_i(x, y) − C)‖²,   P_foot = (x, y, 0), P_head = (x, y, h)

with C the camera centre and d_i the rays' unit directions. The weight of a ray is 1 / σ_i², σ_i
the metric size at its range of the box edge's pixel σ (range × σ_px / f), plus, for the head, the
spread of body heights seen across the ray. With the foot ray alone this is the ray's intersection
with the deck; the head ray adds the range information of the body's apparent height, which is
what a camera looking along the deck lacks. The covariance of (x, y) is the inverse of the normal
matrix. The bottom of a box is the near edge of the footprint and its top the far edge of the
head (for a camera above the head), so the two points are moved by ``footprint_radius_m`` toward
and away from the camera along the ray's azimuth.

**Vehicles** (:func:`place_cuboid`): a vehicle is a cuboid of known length, width and height.
Its projected bounding box at (x, y, yaw) is fitted to the box's seen edges (scipy's
``least_squares`` from four headings); the box pins the position, while the heading it leaves is
ambiguous (a box is the same for a cuboid and its mirror image about the viewing ray, and for
both ends), so the fit reports the position and its covariance only.

Boxes are [x0, y0, x1, y1] in pixels (SPEC 1 convention), positions in deck metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from patriot.geometry.camera import Camera, pixel_rays, project_points

# A crew member about 1.75 m tall in a cranial helmet and boots: the box spans about 1.8 m.
PERSON_HEIGHT_M = 1.8
# How much body heights vary across the deck crew (1σ), metres.
PERSON_HEIGHT_SIGMA_M = 0.07
# Half the depth of a standing person's footprint (boots) and of the head, metres.
PERSON_FOOTPRINT_RADIUS_M = 0.12


@dataclass(frozen=True)
class BoxEnds:
    """Which of a box's edges show the object's own extent (not the image border or an occluder):
    ``left``, ``top``, ``right``, ``bottom``."""

    left: bool = True
    top: bool = True
    right: bool = True
    bottom: bool = True

    def as_array(self) -> np.ndarray:
        """(4,) bool in box order [x0, y0, x1, y1]."""
        return np.array([self.left, self.top, self.right, self.bottom])


def ends_inside_image(box: np.ndarray, camera: Camera, margin_px: float = 1.0) -> BoxEnds:
    """The edges of ``box`` (4,) that lie more than ``margin_px`` inside the image: an edge on the
    border may be where the image ends rather than the object."""
    x0, y0, x1, y1 = (float(v) for v in box)
    low, right, bottom = -0.5 + margin_px, camera.width - 0.5 - margin_px, camera.height - 0.5 - margin_px
    return BoxEnds(x0 > low, y0 > low, x1 < right, y1 < bottom)


@dataclass(frozen=True)
class GroundPoint:
    """A deck position from one camera: ``xy`` (2,) metres, ``covariance`` (2, 2) m²."""

    xy: np.ndarray
    covariance: np.ndarray


def foot_point(box: np.ndarray) -> np.ndarray:
    """The bottom centre (2,) of a box [x0, y0, x1, y1], pixels."""
    return np.array([(box[0] + box[2]) / 2.0, box[3]], dtype=float)


def head_point(box: np.ndarray) -> np.ndarray:
    """The top centre (2,) of a box [x0, y0, x1, y1], pixels."""
    return np.array([(box[0] + box[2]) / 2.0, box[1]], dtype=float)


def _focal_px(camera: Camera) -> float:
    return float(math.sqrt(camera.K[0, 0] * camera.K[1, 1]))


def place_upright(
    camera: Camera,
    box: np.ndarray,
    ends: BoxEnds | None = None,
    *,
    height_m: float = PERSON_HEIGHT_M,
    height_sigma_m: float = PERSON_HEIGHT_SIGMA_M,
    footprint_radius_m: float = PERSON_FOOTPRINT_RADIUS_M,
    edge_sigma_px: float = 1.0,
) -> GroundPoint | None:
    """The deck position of an upright body of ``height_m`` whose box in ``camera`` is ``box``
    [x0, y0, x1, y1] px, from the foot and head rays that ``ends`` marks as seen (default: those
    inside the image), by :func:`place_upright_points`. ``edge_sigma_px``: the σ of the box's top
    and bottom edges. None when neither end is seen or the rays miss the deck (a box above the
    horizon)."""
    box = np.asarray(box, dtype=float).reshape(4)
    ends = ends or ends_inside_image(box, camera)
    return place_upright_points(
        camera,
        foot_point(box) if ends.bottom else None,
        head_point(box) if ends.top else None,
        height_m=height_m,
        height_sigma_m=height_sigma_m,
        footprint_radius_m=footprint_radius_m,
        edge_sigma_px=edge_sigma_px,
    )


def place_upright_points(
    camera: Camera,
    foot_px: np.ndarray | None,
    head_px: np.ndarray | None,
    *,
    height_m: float = PERSON_HEIGHT_M,
    height_sigma_m: float = PERSON_HEIGHT_SIGMA_M,
    footprint_radius_m: float = PERSON_FOOTPRINT_RADIUS_M,
    edge_sigma_px: float = 1.0,
) -> GroundPoint | None:
    """The deck position (x, y) of an upright body of ``height_m`` whose foot appears at pixel
    ``foot_px`` (2,) and head at ``head_px`` (2,) (either None when not seen): the weighted least
    squares over the seen rays of the module docstring, each ray's σ from ``edge_sigma_px`` at its
    range (the head's also from ``height_sigma_m``). None with no pixel, or a ray that never comes
    down to its point's height in front of the camera."""
    rays = [] if foot_px is None else [(np.asarray(foot_px, dtype=float), 0.0, True)]
    rays += [] if head_px is None else [(np.asarray(head_px, dtype=float), height_m, False)]
    if not rays:
        return None
    centre, directions = pixel_rays(camera, np.array([pixel for pixel, _, _ in rays]))
    heights = np.array([z for _, z, _ in rays])
    # range along each ray to its point's height: a ray that never comes down to it misses
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = (heights - centre[2]) / directions[:, 2]
    if not np.all(np.isfinite(reach) & (reach > 0.0)):
        return None
    # the rays' azimuth (from the camera toward the body), for the footprint offsets
    horizontal = directions[0, :2] / max(float(np.linalg.norm(directions[0, :2])), 1e-12)
    focal = _focal_px(camera)
    normal = np.zeros((2, 2))
    rhs = np.zeros(2)
    for direction, z, distance, is_foot in zip(
        directions, heights, reach, [foot for _, _, foot in rays], strict=True
    ):
        # the point on the body the ray should pass: footprint's near edge, head's far edge
        shift = -footprint_radius_m if is_foot else footprint_radius_m
        offset = np.array([shift * horizontal[0], shift * horizontal[1], z])
        sigma2 = (distance * edge_sigma_px / focal) ** 2
        if not is_foot:
            sigma2 += height_sigma_m**2 * (1.0 - direction[2] ** 2)
        projector = np.eye(3) - np.outer(direction, direction)  # removes the along-ray part
        block = projector[:2, :2]  # (x, y) enter P through the first two axes only
        normal += block / sigma2
        rhs += (projector @ (centre - offset))[:2] / sigma2
    if abs(np.linalg.det(normal)) < 1e-18:
        return None
    covariance = np.linalg.inv(normal)
    xy = covariance @ rhs
    return GroundPoint(xy, 0.5 * (covariance + covariance.T))


def cuboid_corners(x: float, y: float, yaw_rad: float, size: tuple[float, float, float]) -> np.ndarray:
    """(8, 3) deck corners of a cuboid (length along its front, width, height; metres) standing
    centred on (x, y) with its front toward ``yaw_rad``."""
    length, width, height = size
    local = np.array(
        [[sx * length / 2, sy * width / 2, z] for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, height)]
    )
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return local @ rotation.T + np.array([x, y, 0.0])


def cuboid_box(
    camera: Camera, x: float, y: float, yaw_rad: float, size: tuple[float, float, float]
) -> np.ndarray:
    """The image box [x0, y0, x1, y1] px of a cuboid's projected corners (all in front of the camera)."""
    pixels, depth = project_points(camera, cuboid_corners(x, y, yaw_rad, size))
    if np.any(depth <= 0):
        return np.full(4, np.nan)
    return np.concatenate([pixels.min(axis=0), pixels.max(axis=0)])


def place_cuboid(
    camera: Camera,
    box: np.ndarray,
    size: tuple[float, float, float],
    ends: BoxEnds | None = None,
    *,
    edge_sigma_px: float = 1.0,
) -> GroundPoint | None:
    """The deck position of a cuboid vehicle of ``size`` (length, width, height; metres) whose box
    in ``camera`` is ``box`` [x0, y0, x1, y1] px: the (x, y, yaw) whose projected box best meets
    the ``ends`` seen (default: the edges inside the image), from the foot ray's deck point and
    four headings; the position of the best fit, its covariance σ²(JᵀJ)⁻¹ marginalised over the
    heading (which a box leaves ambiguous: see the module docstring). None with fewer than three
    edges seen or a foot ray that misses the deck."""
    box = np.asarray(box, dtype=float).reshape(4)
    ends = ends or ends_inside_image(box, camera)
    seen = ends.as_array()
    if seen.sum() < 3:
        return None
    centre, direction = pixel_rays(camera, foot_point(box)[None])
    if direction[0, 2] >= 0.0:
        return None
    start = centre + direction[0] * (-centre[2] / direction[0, 2])
    azimuth = math.atan2(direction[0, 1], direction[0, 0])

    def residuals(params: np.ndarray) -> np.ndarray:
        projected = cuboid_box(camera, params[0], params[1], params[2], size)
        if not np.all(np.isfinite(projected)):
            return np.full(int(seen.sum()), 1e3)
        return (projected - box)[seen] / edge_sigma_px

    best = None
    for turn in (0.0, 0.25 * math.pi, 0.5 * math.pi, 0.75 * math.pi):
        # the box's bottom is the footprint's near edge: start half a width beyond it
        reach = 0.5 * size[1]
        first = np.array(
            [start[0] + reach * math.cos(azimuth), start[1] + reach * math.sin(azimuth), azimuth + turn]
        )
        fit = least_squares(residuals, first, x_scale=np.array([1.0, 1.0, 0.5]), method="lm")
        if best is None or fit.cost < best.cost:
            best = fit
    assert best is not None
    jacobian = best.jac
    information = jacobian.T @ jacobian
    covariance = np.linalg.pinv(information)[:2, :2]  # the edge σ is in the residuals already
    if not np.all(np.isfinite(covariance)):
        return None
    return GroundPoint(best.x[:2].copy(), 0.5 * (covariance + covariance.T))
