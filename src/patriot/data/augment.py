"""Training augmentation: geometric (scale, crop shift, rotation, flip) and photometric (colour,
blur, noise), drawn from a generator the caller seeds per sample, so the same (seed, epoch, index)
always gives the same augmented sample — whatever the worker count, and after ``--resume``.

Photometric changes use OpenCV (:func:`cv2.GaussianBlur`, :func:`cv2.cvtColor`).
"""

from __future__ import annotations

from dataclasses import dataclass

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
        """Colour jitter, then blur, then noise, on a BGR uint8 image (H, W, 3); returns uint8."""
        image = image_bgr.astype(np.float32)
        if self.saturation > 0:
            grey = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY).astype(np.float32)[..., None]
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
        if self.noise > 0 and rng.random() < self.noise:
            image = image + rng.normal(0.0, rng.uniform(0.5, self.noise_sigma), image.shape).astype(
                np.float32
            )
        return np.clip(image, 0, 255).astype(np.uint8)


def sample_rng(seed: int, epoch: int, index: int) -> np.random.Generator:
    """The generator of one sample's augmentation: a function of (seed, epoch, index) only."""
    return np.random.default_rng([int(seed), int(epoch), int(index)])
