"""The settings of the outline's type comparison (:mod:`patriot.pipelines.outline_types`): whether
the rival types' meshes are fitted where a track is unsure of its type, and how their fits become
type evidence.

The score. Each type's outline is fitted from the same start and its points' distances to the
image edges ``r`` (px) are scored with a robust Gaussian: ``min(r² / σ², outlier_sigmas²)`` per
point, a point whose search found no edge counting as an outlier; the cost is the mean over the
points searched (so a larger mesh is not penalised for its length). The log-likelihood is
``−½ · n · (cost − best cost)`` with ``n`` the outline's independent points (the fewest points
searched among the types, over ``points_per_independent``), times ``weight``, capped at
``−max_log_odds``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields


@dataclass(frozen=True)
class OutlineTypesConfig:
    """The outline's type comparison (module doc); pixels at the image's scale, nats.

    ``enabled``: fit the rival types' outlines where the track is unsure of its type (its
    prediction names ``type_candidates``) or the solver compared several types. Off by default:
    on the validation suite (``hrnet``, deck solver, outline on; ``benchmarks/outline_types.py`` →
    ``benchmarks/results/outline_types_validation.json``) it gave the same share of aircraft steps
    with the right type, the same false aircraft a step and the same share in spec as with it off,
    scenario by scenario (an unsupported best fit gives no evidence:
    :func:`patriot.pipelines.outline_types.outline_log_likelihoods`), while its fits come out of
    the step's outline budget.
    ``compare_mismatched``: fit every type where the refinement found the pose's own type's
    outline of the wrong shape (its median residual over ``max_median_residual_px``), a sure
    track's too. Off: an MH-60 with its rotors spread fits its own mesh at a median of about
    0.77 px (its thin blades), over that bound at every step, so it is compared at every step and
    a rival fitted from the MH-60's keypoint pose wins often enough to turn its belief (on the
    validation suite, ``benchmarks/results/outline_types_validation.json``).
    ``sigma_px``: the residual scale: a matching mesh's points lie a median 0.34–0.55 px from their
    edges (:mod:`patriot.pipelines.outline_config`, Shape), so 0.5 px is the image's edge noise.
    ``outlier_sigmas``: beyond this many σ a point is an outlier at a fixed cost; 2 σ = 1 px, the
    fit's own inlier bound.
    ``points_per_independent``: neighbouring outline points share one edge, one blur, and are one
    pixel apart: about ten of them count as one independent measurement (the same count the
    outline's covariance inflation takes).
    ``weight`` (in (0, 1]): the share of that log-likelihood counted.
    ``max_log_odds``: the most one step's outlines say against a type; as the keypoint fits'
    bound (:class:`patriot.tracking.type_belief.TypeBeliefConfig`), a step's view can mislead (a
    part hidden, edges of a neighbour), several steps together decide.
    """

    enabled: bool = False
    compare_mismatched: bool = False
    sigma_px: float = 0.5
    outlier_sigmas: float = 2.0
    points_per_independent: float = 10.0
    weight: float = 1.0
    max_log_odds: float = 3.0

    def __post_init__(self) -> None:
        for item in fields(self):
            if item.name in ("enabled", "compare_mismatched"):
                continue
            value = getattr(self, item.name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"OutlineTypesConfig.{item.name} must be a finite number > 0, got {value!r}")
        if self.weight > 1.0:
            raise ValueError("OutlineTypesConfig.weight must be in (0, 1]")
