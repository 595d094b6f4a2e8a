"""Repeat-factor sampling (LVIS; Gupta, Dollár and Girshick 2019, §4): images with rare classes are
shown more often in an epoch.

Each category ``c`` has the fraction ``f_c`` of training images that contain it; image ``i``'s repeat
factor is ``r_i = max over its categories c of max(1, sqrt(t / f_c))`` for a threshold ``t`` (an
image without a category has ``r_i = 1``). Epoch ``e`` shows image ``i`` ``floor(r_i)`` times, plus
once more with probability ``r_i − floor(r_i)`` (stochastic rounding), drawn from a generator seeded
by (seed, epoch) only, so an epoch's samples, and with them an exact ``--resume``, are a function of
the seed and the epoch. Detectron2's ``RepeatFactorTrainingSampler`` follows the same recipe; this
one is written against the engine's (seed, epoch) data order rather than a torch sampler.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from patriot.errors import PatriotError

# third element of the (seed, epoch, stream) seed of the stochastic rounding; apart from the
# epoch permutation's (seed, epoch) stream
ROUNDING_STREAM = 1


@dataclass(frozen=True)
class RepeatFactors:
    """Per-image repeat factors of one training set. ``factors`` (n,) float ≥ 1, one per dataset
    index; ``category_fraction`` the fraction ``f_c`` of images containing each category (by name);
    ``category_factor`` each category's ``max(1, sqrt(t / f_c))``."""

    threshold: float
    factors: np.ndarray
    category_fraction: dict[str, float]
    category_factor: dict[str, float]

    def summary(self) -> dict[str, object]:
        """JSON-ready record: threshold, expected images per epoch, per-category f_c and factor."""
        return {
            "threshold": self.threshold,
            "images": len(self.factors),
            "expected_per_epoch": round(float(self.factors.sum()), 2),
            "category_fraction": {k: round(v, 5) for k, v in self.category_fraction.items()},
            "category_factor": {k: round(v, 4) for k, v in self.category_factor.items()},
        }


def repeat_factors(image_categories: Sequence[set[str]], threshold: float) -> RepeatFactors:
    """The repeat factors of images whose categories are ``image_categories`` (one set of category
    names per dataset index) for threshold ``t`` (a fraction of images, in (0, 1])."""
    if not 0.0 < threshold <= 1.0:
        raise PatriotError(f"--repeat-factor {threshold:g}: a fraction of images, above 0 and at most 1")
    n = len(image_categories)
    if n == 0:
        raise PatriotError("--repeat-factor: no training images")
    counts: dict[str, int] = {}
    for categories in image_categories:
        for name in categories:
            counts[name] = counts.get(name, 0) + 1
    fraction = {name: counts[name] / n for name in sorted(counts)}
    category_factor = {name: max(1.0, math.sqrt(threshold / f)) for name, f in fraction.items()}
    factors = np.array(
        [max((category_factor[c] for c in categories), default=1.0) for categories in image_categories],
        dtype=float,
    )
    return RepeatFactors(threshold, factors, fraction, category_factor)


def epoch_repeats(factors: np.ndarray, seed: int, epoch: int) -> np.ndarray:
    """(n,) int ≥ 1: how many times each image is shown in ``epoch`` (stochastic rounding of
    ``factors``, a function of (seed, epoch) only)."""
    whole = np.floor(factors)
    draws = np.random.default_rng([int(seed), int(epoch), ROUNDING_STREAM]).random(len(factors))
    return (whole + (draws < factors - whole)).astype(int)


def epoch_samples(factors: np.ndarray, seed: int, epoch: int) -> list[tuple[int, int]]:
    """The (index, copy) samples of ``epoch`` in the order the engine shows them: image ``index``'s
    copies 0 … repeats − 1, all shuffled by ``default_rng([seed, epoch])`` (the engine's epoch
    order). Copy k > 0 draws its own augmentation (:func:`patriot.data.augment.sample_rng`)."""
    repeats = epoch_repeats(factors, seed, epoch)
    samples = [(index, copy) for index, count in enumerate(repeats.tolist()) for copy in range(count)]
    order = np.random.default_rng([int(seed), int(epoch)]).permutation(len(samples))
    return [samples[k] for k in order.tolist()]
