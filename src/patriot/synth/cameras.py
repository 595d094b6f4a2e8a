"""Camera changes the renderer needs: a resolution scale and a slightly wrong calibration."""

from __future__ import annotations

import numpy as np

from patriot.geometry.camera import Camera
from patriot.synth.meshes.primitives import rotation_about_axis


def scale_camera(camera: Camera, scale: float) -> Camera:
    """The same camera with its image scaled by ``scale`` (e.g. 0.5: 1920×1080 → 960×540).

    In the SPEC 1 convention (pixel centres at integers) a pixel edge sits at −0.5, so the edges
    scale, not the centres: u' + 0.5 = s·(u + 0.5), i.e. K' = [[s·fx, s·skew, s·(cx + 0.5) − 0.5],
    [0, s·fy, s·(cy + 0.5) − 0.5], [0, 0, 1]]. Distortion acts on normalized coordinates and stays.
    """
    if scale == 1.0:
        return camera
    K = camera.K
    scaled = np.array(
        [
            [scale * K[0, 0], scale * K[0, 1], scale * (K[0, 2] + 0.5) - 0.5],
            [0.0, scale * K[1, 1], scale * (K[1, 2] + 0.5) - 0.5],
            [0.0, 0.0, 1.0],
        ]
    )
    width, height = round(camera.width * scale), round(camera.height * scale)
    return Camera(camera.name, width, height, scaled, camera.dist.copy(), camera.R.copy(), camera.t.copy())


def jitter_camera(
    camera: Camera, rotation_deg: float, focal_relative: float, rng: np.random.Generator
) -> Camera:
    """The camera as it really is when its calibration is slightly wrong.

    Rotates the camera about its own centre by a random small rotation (each axis drawn with
    standard deviation ``rotation_deg``) and scales both focal lengths by 1 + N(0, focal_relative).
    The centre stays where it is.
    """
    if rotation_deg == 0 and focal_relative == 0:
        return camera
    axis_angle = np.radians(rng.normal(0.0, rotation_deg, 3)) if rotation_deg else np.zeros(3)
    angle = float(np.linalg.norm(axis_angle))
    delta = rotation_about_axis(axis_angle, angle) if angle > 0 else np.eye(3)
    R = delta @ camera.R
    t = -R @ camera.center
    K = camera.K.copy()
    if focal_relative:
        factor = 1.0 + rng.normal(0.0, focal_relative)
        K[0, 0] *= factor
        K[1, 1] *= factor
        K[0, 1] *= factor
    return Camera(camera.name, camera.width, camera.height, K, camera.dist.copy(), R, t)
