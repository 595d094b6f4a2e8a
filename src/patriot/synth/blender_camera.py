"""Blender's camera model in NumPy: the OpenCV camera (SPEC 1) as Blender camera settings, and back.

No ``bpy`` needed: :func:`blender_camera` turns a :class:`~patriot.geometry.camera.Camera` into the
lens, sensor, shift, pixel aspect and world matrix that :mod:`patriot.synth.blender_renderer` gives
Blender; :func:`project_blender` projects points the way Blender's view plane does (an independent
model for the tests); :func:`pinhole_remap` handles what Blender cannot (skew, lens distortion).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from patriot.errors import PatriotError
from patriot.geometry.camera import Camera, undistort_pixels

SENSOR_WIDTH_MM = 36.0
DISTORTION_OVERSAMPLING = 2


@dataclass(frozen=True)
class BlenderCamera:
    """A Blender camera and render settings that reproduce a zero-skew, undistorted :class:`Camera`.

    lens_mm over sensor_width_mm (horizontal sensor fit); shift_x, shift_y in units of the image
    width (Blender's convention); pixel_aspect_x/y ≥ 1; matrix_world (4, 4) camera → deck, with the
    Blender camera's axes (x right, y up, looking along −z).
    """

    width: int
    height: int
    lens_mm: float
    sensor_width_mm: float
    shift_x: float
    shift_y: float
    pixel_aspect_x: float
    pixel_aspect_y: float
    matrix_world: np.ndarray


# OpenCV camera axes (x right, y down, z forward) from Blender camera axes (x right, y up, z back)
_CV_FROM_BLENDER = np.diag([1.0, -1.0, -1.0])


def blender_camera(camera: Camera) -> BlenderCamera:
    """The Blender camera of ``camera`` (which must have zero skew and no distortion).

    Blender's view plane (BKE_camera_params_compute_viewplane) with a horizontal sensor fit puts the
    optical axis at column W/2 − shift_x·W and row H/2 + shift_y·W/ycor from the top (ycor = pixel
    aspect y/x, continuous coordinates with pixel centres at +0.5), and fx = lens/sensor·W,
    fy = fx/ycor. SPEC 1 pixel u is continuous coordinate u + 0.5.
    """
    K, W, H = camera.K, camera.width, camera.height
    if abs(K[0, 1]) > 1e-9 * K[0, 0] or np.any(camera.dist):
        raise ValueError(f"camera {camera.name!r}: Blender cameras have no skew and no distortion")
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    # fy = fx · aspect_x / aspect_y, both at least 1
    aspect_x, aspect_y = (fy / fx, 1.0) if fy >= fx else (1.0, fx / fy)
    ycor = aspect_y / aspect_x
    matrix = np.eye(4)
    matrix[:3, :3] = camera.R.T @ _CV_FROM_BLENDER
    matrix[:3, 3] = camera.center
    return BlenderCamera(
        width=W,
        height=H,
        lens_mm=fx * SENSOR_WIDTH_MM / W,
        sensor_width_mm=SENSOR_WIDTH_MM,
        shift_x=(W / 2 - (cx + 0.5)) / W,
        shift_y=((cy + 0.5) - H / 2) * ycor / W,
        pixel_aspect_x=aspect_x,
        pixel_aspect_y=aspect_y,
        matrix_world=matrix,
    )


def project_blender(params: BlenderCamera, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project (n, 3) deck points the way Blender's camera does: SPEC 1 pixels (n, 2), depth (n,).

    An independent model of Blender's view plane (see :func:`blender_camera`) for checking the
    conversion against :func:`patriot.geometry.camera.project_points`.
    """
    W, H = params.width, params.height
    ycor = params.pixel_aspect_y / params.pixel_aspect_x
    local = (np.asarray(points, dtype=float) - params.matrix_world[:3, 3]) @ params.matrix_world[:3, :3]
    depth = -local[:, 2]
    # view plane in "x pixel" units at unit distance: half-width W/2 ↔ sensor/2 over lens
    pixsize = params.sensor_width_mm / params.lens_mm / W
    xmin = -0.5 * W + params.shift_x * W
    ymin = -0.5 * ycor * H + params.shift_y * W
    x = local[:, 0] / depth / pixsize  # x pixel units from the optical axis
    y = local[:, 1] / depth / pixsize
    column = x - xmin  # continuous, from the left edge
    row_from_bottom = (y - ymin) / ycor
    pixels = np.column_stack([column - 0.5, (H - row_from_bottom) - 0.5])
    return pixels, depth


def pinhole_remap(
    camera: Camera, oversampling: int = DISTORTION_OVERSAMPLING
) -> tuple[Camera, np.ndarray, np.ndarray]:
    """A zero-skew undistorted pinhole covering ``camera``'s view, and the cv2.remap maps (H, W) to it.

    Each output pixel's ray (:func:`patriot.geometry.camera.undistort_pixels`) is projected into a
    pinhole with focal lengths ``oversampling``·(fx, fy) shifted to cover all rays with a margin.
    """
    us, vs = np.meshgrid(np.arange(camera.width, dtype=float), np.arange(camera.height, dtype=float))
    normalized = undistort_pixels(camera, np.column_stack([us.ravel(), vs.ravel()]))
    fx, fy = oversampling * camera.K[0, 0], oversampling * camera.K[1, 1]
    u, v = fx * normalized[:, 0], fy * normalized[:, 1]
    u0, v0 = np.floor(u.min()) - 2, np.floor(v.min()) - 2
    width, height = int(np.ceil(u.max() - u0)) + 3, int(np.ceil(v.max() - v0)) + 3
    if width > 3 * oversampling * camera.width or height > 3 * oversampling * camera.height:
        raise PatriotError(f"camera {camera.name!r}: lens distortion too strong to render")
    K = np.array([[fx, 0.0, -u0], [0.0, fy, -v0], [0.0, 0.0, 1.0]])
    map_x = (u - u0).reshape(camera.height, camera.width).astype(np.float32)
    map_y = (v - v0).reshape(camera.height, camera.width).astype(np.float32)
    return Camera(camera.name, width, height, K, np.zeros(5), camera.R, camera.t), map_x, map_y
