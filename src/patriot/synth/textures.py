"""Procedural textures for the shaders: one tiling, mipmapped RGBA noise image.

Channels: r fine grain (σ 1 px), g blotches (σ 6 px), b patches (σ 24 px), a streaks (long along the
image's x: tyre marks when sampled in deck x, y). Made by filtering white noise with Gaussians in the
frequency domain (NumPy FFT), so every channel tiles seamlessly; fixed seed, so every run and every
machine renders the same deck.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np


def _band(white: np.ndarray, sigma_x: float, sigma_y: float) -> np.ndarray:
    size = white.shape[0]
    fy = np.fft.fftfreq(size)[:, None]
    fx = np.fft.fftfreq(size)[None, :]
    gain = np.exp(-2.0 * np.pi**2 * ((fx * sigma_x) ** 2 + (fy * sigma_y) ** 2))
    band = np.real(np.fft.ifft2(np.fft.fft2(white) * gain))
    lo, hi = np.percentile(band, [1.0, 99.0])
    return np.clip((band - lo) / (hi - lo), 0.0, 1.0)


@lru_cache(maxsize=2)
def noise_texture(size: int = 512, seed: int = 20240) -> np.ndarray:
    """(size, size, 4) uint8 tiling noise (see the module docstring)."""
    rng = np.random.default_rng(seed)
    channels = [
        _band(rng.standard_normal((size, size)), 1.0, 1.0),
        _band(rng.standard_normal((size, size)), 6.0, 6.0),
        _band(rng.standard_normal((size, size)), 24.0, 24.0),
    ]
    streaks = _band(rng.standard_normal((size, size)), 40.0, 1.2)
    channels.append(np.clip((streaks - 0.6) / 0.3, 0.0, 1.0))
    return (np.stack(channels, axis=2) * 255.0 + 0.5).astype(np.uint8)
