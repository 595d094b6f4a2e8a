"""The outline refinement's settings (:mod:`patriot.pipelines.outline`): how far it searches, when
it trusts a fit, when a fit may overrule the tracker's prediction, and what a time step may spend.

Thresholds that decide what is kept are chosen on the validation suite
(``benchmarks/outline_thresholds.py`` → ``benchmarks/results/outline_thresholds_validation.json``:
the ``hrnet`` pipeline over the suite with one field moved at a time around its default); results
are reported on the evaluation suite. The search's reach, the occluder margin, the covariance's
scale and the budgets are bounds of the geometry or of the machine, and each field says why its
value is what it is.

Support. A fit is kept only when enough of the outline lies on edges: ``min_points`` edge points
found and ``min_inlier_fraction`` of them within 1 px, or ``min_supported_fraction`` with
``min_supported_inliers`` such points (a far camera among the views pulls the fraction down while
the near ones hold hundreds). It must also stay near its start (``max_shift_m``,
``max_turn_deg``): the edge search reaches a few pixels, so a far move means it locked onto
something else.

The prediction. Along its fuselage an aircraft's outline is much alike over metres, so a start a
few metres off can settle there, well supported and wrong; and a partly hidden aircraft's outline
fits a wrong pose as well as the right one (an aircraft half behind another can hold as many edge
points within 1 px a metre and several degrees off as at its true pose), while a fit that puts a
biased track right holds far more. So a fit farther than ``prior_agreement_m`` /
``prior_agreement_deg`` from the tracker's prediction stands only with
``min_inliers_to_overrule`` edge points within 1 px.

Shape. The model is the type's nominal mesh unless the refiner is given each aircraft's own. With
a matching mesh the matched outline points lie on their edges to the image's edge noise (a median
point-to-edge distance of 0.34–0.39 px on clean 960x540 renders with sensor noise σ 2, up to
0.45–0.55 px under heavy noise, blur and JPEG); a model grossly unlike the aircraft that the
support gates let through (8 % scaled, the other wing state) puts part of its outline a pixel or
more off the edges the rest has settled on (0.5–0.8 px). A fit whose median exceeds
``max_median_residual_px`` is of the wrong shape and is not kept.

A real airframe of the type, its length and span a few percent off the model's (2–4 %), is not
told from image noise this way (0.43–0.55 px), and its fit at the model's scales is biased: the
outline's far ends sit a pixel off and pull the heading and the position (on the validation
scenario ``benchmarks/scenarios/airframe-mismatch.json`` a median 0.26–0.35° and 0.13 m off,
p95 0.70–0.76°), while its covariance, from hundreds of points, says it is precise. So a trusted
fit is fitted once more with the model's length and span scales as nuisance parameters
(``scale_prior_sigma``; :class:`patriot.geometry.outline.ScalePrior`) from where it ended, and
that fit is kept where the larger of its scales' departures from 1 lies between
``min_scale_departure`` and ``max_scale_departure``: under the lower bound the airframe is the
model (a nominal airframe's scale fit finds its span up to about a percent short, the blur of thin
wing tips and fins, and the extra freedom costs a few hundredths of a degree: the fit at the
model's scales stands, unchanged), above the upper one the model is wrong, not a real airframe
of its type (an 8 %-small mesh's scale fit ends 5.5–7 % off; its fit at its own scales goes to
the shape check). A kept scale fit's covariance is the pose's marginal
over the scales, so the information combination with the keypoint pose weighs what the outline
still pins down. On that scenario the scale fit finds each airframe's length and span within
0.3 % and puts every pose in spec (1 m, 0.5°) from oracle or HRNet keypoint starts, where the fit
at the model's scales has 65 % (``benchmarks/outline_mismatch.py``). The tail height is not
fitted.

Trust. A kept fit and the keypoint pose it started from are two estimates of one pose, each with
a covariance from its own residuals and Jacobian, so each says how well what entered it (the
cameras, the keypoints, the outline's pixels) pins x, y and yaw. They are combined by their
information (``keypoint_covariance_inflation``; :mod:`patriot.pipelines.outline_trust`): an
aircraft seen large in several cameras takes the outline's pose, whose yaw its hundreds of
pixels pin far tighter; one seen in a single far camera, small or cut by the image's edge, whose
outline pins the yaw no better than the keypoints, lies between the two. Where they disagree
beyond ``fusion_max_chi2`` the fit stands alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from patriot.geometry.outline import ScalePrior
from patriot.pipelines.outline_trust import CHI2_99_3DOF
from patriot.pipelines.outline_types_config import OutlineTypesConfig

VALIDATION_SWEEP = "benchmarks/outline_thresholds.py → benchmarks/results/outline_thresholds_validation.json"
TRUST_SWEEP = (
    "benchmarks/outline_thresholds.py with keypoint_covariance_inflation 1 as the default: "
    "--set keypoint_covariance_inflation=none → benchmarks/results/outline_trust_validation.json; "
    "--no-baseline --set keypoint_covariance_inflation=4 → "
    "benchmarks/results/outline_trust_validation_inflation4.json"
)


@dataclass(frozen=True)
class OutlineConfig:
    """When to refine and when to trust it (module doc). Lengths in metres, angles in degrees,
    image quantities in pixels / grey levels per pixel. Each field's note says what it does and
    where its value comes from: chosen on the validation suite (:data:`VALIDATION_SWEEP`), a bound
    of the geometry or the machine, or not swept yet."""

    search_px: tuple[float, ...] = (6.0, 4.0, 3.0, 2.0, 2.0)
    """Half-length (px) of each point's search along its normal, one entry per pass of the fit.
    A bound of the geometry: the first pass reaches past the keypoint solve's 2–3 px error with
    room to spare, and the range shrinks pass by pass so the last ones look only near the edge the
    fit has settled on."""

    min_edge: float = 8.0
    """Weakest image gradient (grey levels per px, of the blurred Sobel gradient) taken for an edge.
    Sensor noise alone (σ 2 grey levels) gives gradients under 1 grey level per px; the floor keeps
    the search on contrast edges, not on deck texture. Not swept (``--set min_edge=...`` does)."""

    max_shift_m: float = 1.5
    """Farthest (m) a trusted fit may move from its start; farther, the search locked onto
    something else. Not swept (``--set max_shift_m=...`` does)."""

    max_turn_deg: float = 5.0
    """Largest turn (deg) a trusted fit may make from its start (as ``max_shift_m``). Not swept
    (``--set max_turn_deg=...`` does)."""

    min_points: int = 60
    """Fewest edge points (the outline's points whose search found an edge) for a fit to count at
    all; below it the few points do not pin three degrees of freedom. Not swept (``--set
    min_points=...`` does)."""

    min_inlier_fraction: float = 0.4
    """Share of the found edge points within 1 px of their edge that makes a fit supported.
    Chosen on the validation suite (:data:`VALIDATION_SWEEP`)."""

    min_supported_fraction: float = 0.3
    """Lower share that is enough with ``min_supported_inliers`` points within 1 px (a far camera
    among the views pulls the share down while the near ones hold hundreds). Not swept (``--set
    min_supported_fraction=...`` does)."""

    min_supported_inliers: int = 350
    """Edge points within 1 px that, at ``min_supported_fraction``, make a fit supported (at the
    suites' 960x540 frames).
    Chosen on the validation suite (:data:`VALIDATION_SWEEP`)."""

    polish_from_fraction: float = 0.2
    """A fit not supported but with at least this share within 1 px is run once more from where it
    ended (one search schedule from about 30° off can end on the way). Not swept: the polish only
    adds a fit, which must pass the support gates."""

    covariance_inflation: float = 10.0
    """Factor on the fit's formal covariance σ²·(JᵀJ)⁻¹ handed to the tracker. Neighbouring outline
    points' errors are correlated (one image edge, one blur, points 0.15 m apart on the mesh), so
    the formal covariance, which takes hundreds of points as independent, is too small: 10 counts
    about ten neighbouring points as one independent measurement. It scales the tracker's weight
    of the outline pose and decides no fit's fate, so it is not a threshold of the sweep."""

    occluder_margin_px: int = 2
    """Pixels a nearer aircraft's silhouette is grown by before it blocks the search: the gradient's
    σ 0.8 px smoothing and 3×3 Sobel (:func:`patriot.geometry.outline.edge_gradients`) spread its
    edge over about a pixel each side. A bound of the edge filter."""

    prior_gate_m: float = 5.0
    """Farthest (m) the tracker's prediction may be from a pose to be taken for its prior: the
    encdec network's positions are up to 3–5 m off (p95). A bound of the networks' error."""

    duplicate_prior_m: float = 12.0
    """A pose with no prior within ``prior_gate_m`` but one within this (m) is taken for a second
    estimate of that aircraft (a box on part of it, a seam between cameras), not an occluder nor a
    new aircraft: under the types' 17–20 m lengths, as a box on part of an aircraft puts its pose
    within the aircraft. Not swept (``--set duplicate_prior_m=...`` does)."""

    prior_agreement_m: float = 0.5
    """Distance (m) from the prediction within which a fit agrees with it; a fit farther must hold
    ``min_inliers_to_overrule`` points within 1 px.
    Chosen on the validation suite (:data:`VALIDATION_SWEEP`)."""

    prior_agreement_deg: float = 1.0
    """Turn (deg) from the prediction within which a fit agrees with it (as
    ``prior_agreement_m``).
    Chosen on the validation suite (:data:`VALIDATION_SWEEP`)."""

    min_inliers_to_overrule: int = 250
    """Edge points within 1 px (at the suites' 960x540 frames) a fit beyond the agreement bounds
    needs to overrule the prediction.
    Chosen on the validation suite (:data:`VALIDATION_SWEEP`)."""

    retry_turns_deg: tuple[float, ...] = (-8.0, -4.0, 4.0, 8.0)
    """Turns (deg) from the pose tried when no fit from it or the prediction is trusted: steps of
    4°, under twice ``max_turn_deg``, so with the pose itself the starts' reach runs to ±13°
    without a gap. A bound of the fit's reach."""

    sweep_turns_deg: tuple[float, ...] = tuple(
        float(turn) for turn in (*range(-36, -11, 4), *range(12, 37, 4))
    )
    """Turns (deg) of the heading sweep where nothing else fits: ±12°, ±16°, ... ±36°, in steps of
    4° (under twice ``max_turn_deg``: no gap between the starts' reach), from the retry turns' reach
    past the encdec network's 15–35° heading errors. A bound of the networks' error."""

    new_aircraft_shifts_m: tuple[float, ...] = (-3.0, -1.5, 1.5, 3.0)
    """Moves (m) along the camera ray tried for a new aircraft: steps of ``max_shift_m``, past the
    2–2.5 m the encdec network's box-centre position is off along that ray in a new aircraft's
    first frames. A bound of the networks' error."""

    workers: int = 2
    """Threads searching the step's aircraft side by side; 1: one after another, in the calling
    thread. The poses are the same whatever the number."""

    max_fits_per_step: int | None = 120
    """At most this many fits in a time step (a fit: the search from one start pose); a search
    stage whose fits are more than those left does not run. With the default retries one search
    runs at most 40 fits (a new aircraft: 1 + 1 + 4 + 20 + 14; a tracked one 21, a second estimate
    of one 6), so a step of two aircraft is never cut. None: no bound."""

    budget_s: float | None = None
    """Wall seconds from the step's start after which no search stage starts (one running
    finishes: a step overruns it by up to a stage); what it cuts depends on the machine and its
    load. None: no bound."""

    max_median_residual_px: float | None = 0.6
    """Largest median point-to-edge distance (px) over a fit's matched outline points for the fit
    to be taken for the aircraft's shape (module doc: Shape); above it the keypoint pose stands,
    marked ``outline = "mismatch"``. None: off.
    Chosen on the validation suite (:data:`VALIDATION_SWEEP`)."""

    scale_prior_sigma: float | None = 0.02
    """σ of the Gaussian prior N(1, σ²) on the model's length and span scales, fitted with the
    pose as nuisance parameters (module doc: Shape; :class:`patriot.geometry.outline.ScalePrior`).
    None: the model's scales are held at 1. 0.03: real airframes of a type differ from its model
    by a few percent in their parts.
    Chosen on the validation scenario ``benchmarks/scenarios/airframe-mismatch.json``
    (``benchmarks/outline_mismatch.py`` → ``benchmarks/results/outline_mismatch.json``)."""

    scale_search_px: tuple[float, ...] = (3.0, 2.0, 2.0, 2.0)
    """Half-lengths (px) of the scale fit's passes (as ``search_px``), from where the fit at the
    model's scales ended, within a pixel or two of the edges. Under the robust loss the outline's
    ends, the points a scale moves most, count fully only once within a pixel of their edges, so
    the scales settle over a few passes: on a rendered airframe 3 % long (the scale-fit test's),
    three passes leave the length 0.6 % short, four 0.2 %. A bound of the fit's convergence."""

    min_scale_departure: float = 0.015
    """Smallest departure of a fitted scale from 1 (either of the two) for the scale fit to be
    kept over the fit at the model's scales (module doc: Shape). Chosen on the validation
    scenario (``benchmarks/outline_mismatch.py``: its airframes' fits depart 2.3–3.8 %) and on
    nominal airframes: the built-in scenario's (``benchmarks/outline.py``: their scale fits depart
    up to 1.1 %, so every fit stays at the model's scales, the poses as without the scale fit) and
    two validation suite scenes (``benchmarks/outline_thresholds.py --suite
    benchmarks/scenarios/validation-two`` → ``benchmarks/results/outline_scale_validation.json``,
    ``--set scale_prior_sigma=none`` → ``outline_scale_validation_held.json``: 96.25 % in spec
    either way, heading p95 0.32° against 0.29°, distance p95 0.13 m against 0.20 m)."""

    max_scale_departure: float = 0.05
    """Largest departure of a fitted scale from 1 for the scale fit to be kept: beyond it the
    model is not this airframe's type a few percent off but a wrong model, whose fit at its own
    scales the shape check judges (module doc: Shape). Real airframes are 2–4 % off (the
    "real" stand-in draws them so); the fitted scales are within half a percent of theirs.
    Chosen on the validation scenario (``benchmarks/outline_mismatch.py``: the 8 %-small model's
    scale fit ends 5.5–7 % off)."""

    scale_confirmations: int = 3
    """Scale fits in a row that leave a track's airframe at the model's scales before its fits
    skip the scale fit (:mod:`patriot.pipelines.outline_scale_memory`); ≤ 0: every fit runs it.
    More than one, so that one fit read short of a departure (a blurred far view) does not stop a
    mismatched airframe's scale fits. Measured against every fit scaled (``scale_skip_steps=0``)
    with the hrnet pipeline, tracked, on the validation scenario
    ``benchmarks/scenarios/airframe-mismatch.json`` (its airframes 2–4 % off their model:
    ``benchmarks/results/outline_scale_memory_mismatch.json``) and two validation suite scenes of
    nominal airframes (``outline_scale_memory_validation.json``; both by
    ``benchmarks/outline_thresholds.py --set scale_skip_steps=0``): the same in spec, p95 errors,
    false aircraft and ID switches on both."""

    scale_skip_steps: int = 10
    """Time steps a confirmed track's fits skip the scale fit before it runs once more (its check);
    ≤ 0: every fit runs it. An airframe's scales do not change: the check is there for a track that
    the tracker hands to another airframe. 10 steps, 2 s at the rigs' 5 Hz, is a tenth of the
    scale fit's cost on a tracked nominal airframe (``benchmarks/live_profile.py``)."""

    search_hold_steps: int = 10
    """Time steps a tracked aircraft whose wide search (retry turns, heading sweep) found no
    trusted fit is held to the narrow fits (from its pose and its prediction) while it stays where
    it was (:mod:`patriot.pipelines.outline_search_memory`); ≤ 0: every search may go wide.
    10 steps, 2 s at the rigs' 5 Hz, as ``scale_skip_steps``: the longest a change the bounds do
    not see (an occluder moving off, the light) waits for a wide search, and a tenth of the wide
    search's fits on an aircraft whose outline nothing fits."""

    search_hold_m: float = 0.5
    """Distance (m) the prediction and the keypoint pose may each move from where a held track's
    wide search failed before it searches wide again: ``prior_agreement_m``, the distance within
    which the refiner takes a fit for the prediction's own place, a third of the reach of one fit
    (``max_shift_m``), so each start lies well within the reach of a start that failed."""

    search_hold_deg: float = 2.0
    """Turn (deg) the prediction and the keypoint pose may each make from where a held track's
    wide search failed (as ``search_hold_m``): half the 4° spacing of the search's turned starts
    (``retry_turns_deg``, ``sweep_turns_deg``), so each new start lies nearer to one that failed
    than those starts lie to each other."""

    scale_prior_edge_noise_px: float = 0.5
    """σ (px) of one outline point's distance to its edge with a matching model, which with
    ``covariance_inflation`` sets how much the scale prior weighs beside the points: the prior
    row counts as ``sqrt(covariance_inflation) × scale_prior_edge_noise_px`` px per σ, so that
    after the inflation the prior's information is its own 1/σ². A matching mesh's inliers lie
    0.4–0.5 px RMS from their edges (module doc: Shape); a bound of the image's edge noise."""

    types: OutlineTypesConfig = field(default_factory=OutlineTypesConfig)
    """Whether the rival types' outlines are fitted where a track is unsure of its type, and how
    their fits weigh as type evidence (:mod:`patriot.pipelines.outline_types`)."""

    keypoint_covariance_inflation: float | None = 4.0
    """Factor on the keypoint solve's covariance where a kept outline fit is combined with the
    keypoint pose by their information (module doc: Trust; :mod:`patriot.pipelines.outline_trust`).
    1 would take the solve's own σ²·(JᵀJ)⁻¹, its keypoints as independent; 4 (σ doubled) counts
    their errors as partly shared (one network's heatmaps, one keypoint model that departs from
    the airframe) and also widens the χ² gate by as much. None: the outline fit stands alone.
    Chosen on the validation suite (:data:`TRUST_SWEEP`): with the hrnet pipeline, in spec 75.2 %
    alone, 78.7 % at 1, 78.8 % at 4 (heading p95 2.37°, 2.36°, 1.98°; false aircraft and identity
    switches the same)."""

    fusion_max_chi2: float = CHI2_99_3DOF
    """Mahalanobis χ² of the outline fit's difference from the keypoint pose (over the sum of
    their covariances) above which the two are not combined and the fit stands alone: one of them
    is grossly wrong. The 99 % point of χ² with 3 degrees of freedom (11.34), a bound of the
    estimates' noise, not swept."""

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ValueError(f"workers must be at least 1, got {self.workers}")
        if self.max_fits_per_step is not None and self.max_fits_per_step < 0:
            raise ValueError(f"max_fits_per_step must be 0 or more, got {self.max_fits_per_step}")
        if self.keypoint_covariance_inflation is not None and not self.keypoint_covariance_inflation > 0:
            raise ValueError(
                f"keypoint_covariance_inflation must be above 0 or None, got {self.keypoint_covariance_inflation}"
            )
        if self.scale_prior_sigma is not None and not self.scale_prior_sigma > 0:
            raise ValueError(f"scale_prior_sigma must be above 0 or None, got {self.scale_prior_sigma}")
        if not 0 <= self.min_scale_departure <= self.max_scale_departure:
            raise ValueError(
                "min_scale_departure must be 0 or more and at most max_scale_departure, got "
                f"{self.min_scale_departure} and {self.max_scale_departure}"
            )
        if not self.scale_prior_edge_noise_px > 0:
            raise ValueError(
                f"scale_prior_edge_noise_px must be above 0, got {self.scale_prior_edge_noise_px}"
            )
        if not (self.search_hold_m >= 0 and self.search_hold_deg >= 0):
            raise ValueError(
                f"search_hold_m and search_hold_deg must be 0 or more, got {self.search_hold_m} and "
                f"{self.search_hold_deg}"
            )
        if self.budget_s is not None and self.budget_s < 0:
            raise ValueError(f"budget_s must be 0 or more, got {self.budget_s}")

    def scale_prior(self) -> ScalePrior | None:
        """The fit's prior on the model's scales (``scale_prior_sigma``), or None where off."""
        if self.scale_prior_sigma is None:
            return None
        weight = math.sqrt(self.covariance_inflation) * self.scale_prior_edge_noise_px
        return ScalePrior(self.scale_prior_sigma, weight)
