"""Training augmentation: geometric (scale, crop shift, rotation, flip) and photometric (colour,
blur, noise, and the degradations of real cameras: low-sun colour cast, haze, motion blur, JPEG
compression), drawn from a generator the caller seeds per sample, so the same (seed, epoch, index)
always gives the same augmented sample — whatever the worker count, and after ``--resume``.

Photometric changes use OpenCV (:func:`cv2.GaussianBlur`, :func:`cv2.cvtColor`,
:func:`cv2.filter2D` with a line kernel turned by :func:`cv2.warpAffine` for motion blur,
:func:`cv2.imencode` / :func:`cv2.imdecode` for JPEG).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np


@dataclass(frozen=True)
class Augmentation:
    """Ranges of the random changes; :meth:`none` switches every one off (validation).

    scale: crop size factor range; shift: centre shift as a fraction of the crop size; rotation_deg:
    ± max in-image rotation; flip: probability of a left-right mirror (keypoints swap by the flip
    pairs); brightness/contrast/saturation: ± max relative change; blur: probability of a Gaussian
    blur with σ up to ``blur_sigma`` px; noise: probability of Gaussian noise with σ up to
    ``noise_sigma`` (in 0–255 grey levels).

    Real-camera degradations (each off at 0, the default, so the draws of the other changes are
    unchanged): warm_cast: probability of a low-sun colour cast, per-channel gains
    :func:`warm_cast_gains` of a strength up to ``warm_cast_strength``; haze: probability of a
    uniform haze ``I·t + A·(1 − t)`` (:func:`apply_haze`) with 1 − t up to ``haze_strength`` toward a
    grey airlight A of level ``haze_level`` shifted toward blue by up to ``haze_blue`` levels;
    motion_blur: probability of a linear motion blur (:func:`motion_blur_kernel`) of a length in
    ``motion_blur_px`` (px, odd lengths) at a uniform angle; jpeg: probability of a JPEG round trip
    at a quality in ``jpeg_quality`` (OpenCV's 0–100 scale).
    """

    scale: tuple[float, float] = (0.8, 1.25)
    shift: float = 0.1
    rotation_deg: float = 10.0
    flip: float = 0.5
    brightness: float = 0.25
    contrast: float = 0.25
    saturation: float = 0.25
    blur: float = 0.3
    blur_sigma: float = 1.5
    noise: float = 0.3
    noise_sigma: float = 6.0
    warm_cast: float = 0.0
    warm_cast_strength: float = 0.3
    haze: float = 0.0
    haze_strength: float = 0.6
    haze_level: tuple[float, float] = (150.0, 230.0)
    haze_blue: float = 25.0
    motion_blur: float = 0.0
    motion_blur_px: tuple[int, int] = (3, 9)
    jpeg: float = 0.0
    jpeg_quality: tuple[int, int] = (35, 90)

    @classmethod
    def camera(cls, base: Augmentation, probability: float = 0.3) -> Augmentation:
        """``base`` with each real-camera degradation switched on at ``probability``."""
        return replace(
            base, warm_cast=probability, haze=probability, motion_blur=probability, jpeg=probability
        )

    @classmethod
    def none(cls) -> Augmentation:
        return cls(
            scale=(1.0, 1.0),
            shift=0.0,
            rotation_deg=0.0,
            flip=0.0,
            brightness=0.0,
            contrast=0.0,
            saturation=0.0,
            blur=0.0,
            noise=0.0,
            warm_cast=0.0,
            haze=0.0,
            motion_blur=0.0,
            jpeg=0.0,
        )

    def geometry(self, rng: np.random.Generator) -> tuple[float, np.ndarray, float, bool]:
        """Draw (scale factor, centre shift (2,) as fractions of the size, rotation degrees, flip)."""
        low, high = self.scale
        scale = float(np.exp(rng.uniform(np.log(low), np.log(high)))) if high > low else low
        shift = rng.uniform(-self.shift, self.shift, 2) if self.shift > 0 else np.zeros(2)
        rotation = float(rng.uniform(-self.rotation_deg, self.rotation_deg)) if self.rotation_deg > 0 else 0.0
        flip = bool(rng.random() < self.flip) if self.flip > 0 else False
        return scale, shift, rotation, flip

    def photometric(self, image_bgr: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """On a BGR uint8 image (H, W, 3), in the order light reaches a camera: low-sun cast, haze,
        colour jitter, blur, motion blur, sensor noise, JPEG; returns uint8 (H, W, 3)."""
        image = image_bgr.astype(np.float32)
        if self.warm_cast > 0 and rng.random() < self.warm_cast:
            image = image * warm_cast_gains(rng.uniform(0.0, self.warm_cast_strength))
        if self.haze > 0 and rng.random() < self.haze:
            amount = rng.uniform(0.0, self.haze_strength)
            airlight = haze_airlight(rng.uniform(*self.haze_level), rng.uniform(0.0, self.haze_blue))
            image = apply_haze(image, 1.0 - amount, airlight)
        if self.saturation > 0:
            source = np.clip(image, 0, 255).astype(np.uint8)  # = image_bgr when nothing came before
            grey = cv2.cvtColor(source, cv2.COLOR_BGR2GRAY).astype(np.float32)[..., None]
            factor = 1.0 + rng.uniform(-self.saturation, self.saturation)
            image = grey + (image - grey) * factor
        if self.contrast > 0:
            factor = 1.0 + rng.uniform(-self.contrast, self.contrast)
            image = image.mean() + (image - image.mean()) * factor
        if self.brightness > 0:
            image = image * (1.0 + rng.uniform(-self.brightness, self.brightness))
        if self.blur > 0 and rng.random() < self.blur:
            sigma = rng.uniform(0.3, self.blur_sigma)
            image = cv2.GaussianBlur(image, (0, 0), sigma)
        if self.motion_blur > 0 and rng.random() < self.motion_blur:
            low, high = self.motion_blur_px
            length = 2 * int(rng.integers(low // 2, high // 2 + 1)) + 1
            image = cv2.filter2D(image, -1, motion_blur_kernel(length, rng.uniform(0.0, 180.0)))
        if self.noise > 0 and rng.random() < self.noise:
            image = image + rng.normal(0.0, rng.uniform(0.5, self.noise_sigma), image.shape).astype(
                np.float32
            )
        result = np.clip(image, 0, 255).astype(np.uint8)
        if self.jpeg > 0 and rng.random() < self.jpeg:
            result = jpeg_round_trip(
                result, int(rng.integers(self.jpeg_quality[0], self.jpeg_quality[1] + 1))
            )
        return result


WARM_CAST_AT_FULL_STRENGTH = np.array([0.0, 2.0 / 3.0, 4.0 / 3.0], dtype=np.float32)
"""BGR gains of the low-sun cast at strength 1: blue to 0, green × 2/3, red × 4/3 (a warm, orange
tint: the blue end of daylight scattered away at a low sun); strength s blends them with 1."""


def warm_cast_gains(strength: float) -> np.ndarray:
    """BGR gains (3,) of a low-sun cast of ``strength`` in [0, 1]: ``1 + s·(full − 1)``."""
    return (1.0 + strength * (WARM_CAST_AT_FULL_STRENGTH - 1.0)).astype(np.float32)


def haze_airlight(level: float, blue: float) -> np.ndarray:
    """BGR airlight (3,) of a haze: grey ``level`` (0–255) with blue raised and red lowered by
    ``blue`` levels (a sea haze under the sky), clipped to 0–255."""
    return np.clip(np.array([level + blue, level, level - blue], dtype=np.float32), 0.0, 255.0)


def apply_haze(image: np.ndarray, transmission: float, airlight: np.ndarray) -> np.ndarray:
    """Koschmieder's haze model with one transmission for the whole image: ``I·t + A·(1 − t)``;
    image (H, W, 3) float32 BGR 0–255, airlight (3,) BGR; returns float32 (H, W, 3)."""
    return image * np.float32(transmission) + airlight.astype(np.float32) * np.float32(1.0 - transmission)


def motion_blur_kernel(length: int, angle_deg: float) -> np.ndarray:
    """A linear motion-blur kernel (length, length) float32 summing to 1: a row of ``length`` ones
    (odd) through the centre, turned by ``angle_deg`` (counter-clockwise as seen; 0 = along image
    x) about the centre with :func:`cv2.getRotationMatrix2D` / :func:`cv2.warpAffine` (bilinear)."""
    if length < 1 or length % 2 == 0:
        raise ValueError(f"motion blur length {length}: not a positive odd number of pixels")
    kernel = np.zeros((length, length), dtype=np.float32)
    kernel[length // 2, :] = 1.0
    centre = ((length - 1) / 2.0, (length - 1) / 2.0)
    turn = cv2.getRotationMatrix2D(centre, float(angle_deg), 1.0)
    kernel = cv2.warpAffine(kernel, turn, (length, length), flags=cv2.INTER_LINEAR)
    return kernel / kernel.sum()


def jpeg_round_trip(image_bgr: np.ndarray, quality: int) -> np.ndarray:
    """The image (H, W, 3) uint8 BGR encoded as JPEG at ``quality`` (0–100) and decoded again."""
    ok, encoded = cv2.imencode(".jpg", image_bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return cv2.imdecode(encoded, cv2.IMREAD_COLOR)


def sample_rng(seed: int, epoch: int, index: int, copy: int = 0) -> np.random.Generator:
    """The generator of one sample's augmentation: a function of (seed, epoch, index) only, and
    of ``copy`` for an image shown more than once in an epoch (repeat-factor sampling; copy 0 is
    the image's first showing and draws what it would without repeats)."""
    key = [int(seed), int(epoch), int(index)] + ([int(copy)] if copy else [])
    return np.random.default_rng(key)
