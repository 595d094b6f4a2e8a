"""Camera effects on a rendered 8-bit BGR image: exposure, motion blur, sensor noise, JPEG.

Applied in that order (as light reaches a real camera: exposure and motion during the exposure,
noise in the sensor, compression last). All randomness comes from the ``rng`` passed in, so a
dataset is reproducible from its seed. Implemented with OpenCV (filter2D, imencode/imdecode).
"""

from __future__ import annotations

import cv2
import numpy as np

from patriot.synth.scenario import Effects


def apply_effects(image: np.ndarray, effects: Effects, rng: np.random.Generator) -> np.ndarray:
    """``image`` (H, W, 3) uint8 BGR with ``effects`` applied; the input is not modified."""
    if not effects.any:
        return image
    out = image
    if effects.exposure_ev:
        out = adjust_exposure(out, effects.exposure_ev)
    if effects.motion_blur_px >= 1.0:
        out = motion_blur(out, effects.motion_blur_px, float(rng.uniform(0.0, 180.0)))
    if effects.noise > 0:
        out = sensor_noise(out, effects.noise, rng)
    if effects.jpeg_quality:
        out = jpeg_round_trip(out, effects.jpeg_quality)
    return out


def adjust_exposure(image: np.ndarray, ev: float) -> np.ndarray:
    """Scale the light by 2**ev (in linear light, approximated by gamma 2.2), clipping at white."""
    lut = np.clip(((np.arange(256) / 255.0) ** 2.2 * 2.0**ev) ** (1 / 2.2) * 255.0 + 0.5, 0, 255)
    return cv2.LUT(image, lut.astype(np.uint8))


def motion_blur(image: np.ndarray, length_px: float, angle_deg: float) -> np.ndarray:
    """A linear blur of ``length_px`` pixels along ``angle_deg`` (0 = horizontal)."""
    size = int(np.ceil(length_px)) | 1
    kernel = np.zeros((size, size), dtype=np.float32)
    centre = (size - 1) / 2
    half = np.array([np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))]) * (length_px - 1) / 2
    shift = 4  # cv2.line's fixed-point sub-pixel bits
    ends = [tuple(round(v * 2**shift) for v in centre + sign * half) for sign in (-1, 1)]
    cv2.line(kernel, ends[0], ends[1], 1.0, 1, cv2.LINE_AA, shift)
    kernel /= kernel.sum()
    return cv2.filter2D(image, -1, kernel, borderType=cv2.BORDER_REFLECT)


def sensor_noise(image: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Shot plus read noise: standard deviation ``sigma`` grey levels at mid-grey, √-scaled."""
    level = image.astype(np.float32)
    std = sigma * np.sqrt(0.25 + 0.75 * level / 128.0)
    noisy = level + rng.standard_normal(image.shape, dtype=np.float32) * std
    return np.clip(noisy + 0.5, 0, 255).astype(np.uint8)


def jpeg_round_trip(image: np.ndarray, quality: int) -> np.ndarray:
    """Encode and decode through JPEG at ``quality`` (1–100)."""
    ok, encoded = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(np.clip(quality, 1, 100))])
    if not ok:
        return image
    return cv2.imdecode(encoded, cv2.IMREAD_COLOR)
