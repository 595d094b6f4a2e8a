"""The per-asset filter: (x, y, yaw) on the deck with velocities, on filterpy's Kalman filter.

State ``s = [x, y, yaw, vx, vy, yaw_rate]`` in (m, m, rad, m/s, m/s, rad/s), deck frame (SPEC 1).
Motion model: constant velocity and constant yaw rate, with white-noise acceleration
(``filterpy.common.Q_discrete_white_noise`` per axis). Measurements are (x, y, yaw) or, for assets
whose heading is unknown (people), (x, y) alone. The yaw innovation is wrapped to (-pi, pi] by
moving the measured yaw onto the branch of the predicted one before ``KalmanFilter.update``.

The process noise is kept low (smooth poses, short-term predictions through occlusion) and
raised only where the data ask for it, by a **bias test**: an exponentially weighted mean (weight
``bias_ewma_alpha``) of the whitened prior innovations, zero-mean with variance
``alpha / (2 - alpha)`` while the model fits, compared with the chi-square quantile of a false-alarm
rate. A change of motion is a persistent bias that crosses it within a few frames.

- **moving** (``manoeuvre_false_alarm``): a biased position (yaw) widens the velocity (yaw-rate)
  uncertainty by ``manoeuvre_*_sigma`` before the update, so the filter follows a turn or a stop.
  (A single yaw jump beyond what an aircraft turns in the time, ``max_yaw_rate_dps``, widens the
  yaw, not the yaw rate: it is a correction, not a turn.)
  A position innovation beyond the **jump gate** (the chi-square quantile of ``jump_false_alarm``,
  2 dof) is a manoeuvre at once where an aircraft could have made it: where a change of velocity
  of at most ``max_speed_change_mps`` since the last measurement (a turn or a stop starting at a
  keyframe, a turn the track coasted behind) brings it within the gate. One farther than that (a
  wrong measurement: a keypoint set on the wrong part of the aircraft, 4.6 m off in 0.2 s, where
  an aircraft changes its motion by 1 m) is no motion: it is held as an outlier (not used; it
  counts in the bias average as an innovation on the gate), and only if the next measurement is
  beyond the gate too is it a jump of the pose, taken as the yaw's correction is: the pose widens
  by it, the velocity does not. One wrong measurement leaves the track as it was; a jump that
  lasts is followed from its second step. A parked track holds a single pose beyond the jump gate
  after any start an aircraft makes from rest (in position as above; in heading after
  ``max_yaw_rate_dps`` × the time) the same way: one wrong fit of a parked aircraft (another
  aircraft's keypoints, an outline fitted back to front) does not end the parked mode; a second
  one in a row does, and the track follows.
  A track whose velocity stays below ``stationary_speed_mps`` and ``stationary_yaw_rate_dps``, or
  not significantly different from zero (chi-square at ``still_confidence``), for
  ``stationary_after_s`` and at least ``stationary_after_updates`` measurements in a row (at one
  time step a second or slower, one measurement would otherwise span the whole wait), none of
  them a detected change of motion (the rates' uncertainty was just widened, so a moving asset
  would look "not significantly moving"), becomes
- **stationary** (parked aircraft must neither jitter nor drift): velocity set to zero and decaying
  (time constant ``velocity_decay_s``), process noise scaled by ``stationary_noise_scale``: the pose
  becomes a long running mean (low jitter) and a prediction through occlusion stays put (no
  drift). The bias test at the much smaller ``parked_false_alarm`` ends the mode: the pose and rate
  uncertainty are re-inflated before the update and the filter catches up with the moving asset.

**Coasting** (a moving asset unmeasured for more than one time step, e.g. behind the island): from
the second prediction without a measurement, the yaw rate decays with the time constant
``coast_yaw_rate_decay_s`` (and the speed with ``coast_speed_decay_s``, 0: kept) instead of being
extrapolated, the rate's variance relaxing towards its initial spread (a first-order Gauss-Markov
rate, as in Singer's manoeuvre model). A taxiing turn is a few seconds long; extrapolated through a
gap it runs the heading away once the turn has ended, while a decayed rate turns the heading by
at most ``rate × τ`` whatever the gap. A measured track, predicted one step at a time, keeps its
constant-rate model.

**Keypoint pixels** (:meth:`ConstantVelocityPoseFilter.update_projection`): where no pose could be
solved (an aircraft seen by one to three keypoints), the pose is corrected from the keypoints'
pixels directly: an iterated extended Kalman update (Gauss–Newton on the prior plus the
reprojection residuals), each iteration filterpy's linear update of the projection linearized at
the current estimate. Residuals beyond ``huber_k`` σ are down-weighted (Huber); the bias tests run
on the update's correction of the pose, which is zero-mean with covariance P·Hᵀ·S⁻¹·H·P while the
model fits, so a turn seen only through keypoints still widens the yaw rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from scipy.stats import chi2

from patriot.records import wrap_rad
from patriot.tracking.measurements import (
    PoseMeasurement,
    ProjectionMeasurement,
    huber_weights,
    projection_innovation,
)


def pose_rows(measured: int, state_size: int) -> np.ndarray:
    """(measured, state_size) measurement matrix of the first ``measured`` states: (x, y) or
    (x, y, yaw) of a state that starts with the pose."""
    return np.hstack([np.eye(measured), np.zeros((measured, state_size - measured))])


@dataclass
class FilterConfig:
    """Process noise and the parked/moving/coasting rules of :class:`ConstantVelocityPoseFilter`
    (module doc); metres, degrees, seconds.

    ``coast_yaw_rate_decay_s``: the time constant of the yaw rate's decay while coasting (0: the
    rate is extrapolated). 1 s: the heading turns at most ``rate × 1 s`` in any gap (20° at a brisk
    20°/s taxiing turn), and over a 1.6 s gap by 0.8 × the extrapolation's turn, halfway between
    a turn that goes on and one that ended as the gap began: the least worst of the two.
    ``coast_speed_decay_s``: the same for the speed (0: extrapolated, the default: a taxiing
    aircraft hidden behind the island goes on at its speed far more often than it stops there).
    ``huber_k``: the keypoint update's Huber threshold in σ (0: plain least squares);
    ``projection_iterations``: its Gauss–Newton iterations (1: the plain extended Kalman update).
    ``max_speed_change_mps``: the largest change of velocity between two measurements that a
    position jump may be read as (module doc): a deck taxi speed, ≈ 10 kt (the tracker's
    ``gate_speed_mps``), from taxiing to a stop or back.
    ``lateral_sigma_mps``: the kinematic filter's white drift across the heading, and
    ``crab_sigma_mps`` the drift it allows where a heading is measured as well as the position
    (:mod:`patriot.tracking.kinematic`; both unused by the constant-velocity filter).
    """

    accel_sigma_mps2: float = 0.3
    yaw_accel_sigma_dps2: float = 0.3
    initial_speed_sigma_mps: float = 3.0
    initial_yaw_rate_sigma_dps: float = 10.0
    stationary_speed_mps: float = 0.2
    stationary_yaw_rate_dps: float = 1.0
    stationary_after_s: float = 1.0
    stationary_after_updates: int = 3
    stationary_noise_scale: float = 0.02
    velocity_decay_s: float = 0.5
    manoeuvre_speed_sigma_mps: float = 1.0
    manoeuvre_yaw_rate_sigma_dps: float = 5.0
    bias_ewma_alpha: float = 0.3
    parked_false_alarm: float = 1e-6
    manoeuvre_false_alarm: float = 1e-3
    jump_false_alarm: float = 1e-4
    max_speed_change_mps: float = 5.0
    still_confidence: float = 0.99
    max_yaw_rate_dps: float = 40.0
    coast_yaw_rate_decay_s: float = 1.0
    coast_speed_decay_s: float = 0.0
    huber_k: float = 2.0
    projection_iterations: int = 3
    lateral_sigma_mps: float = 0.1
    crab_sigma_mps: float = 1.0

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"FilterConfig.{name} must be a finite number >= 0, got {value!r}")
        if not 0.0 < self.bias_ewma_alpha <= 1.0:
            raise ValueError("FilterConfig.bias_ewma_alpha must be in (0, 1]")
        if not 0.0 < self.still_confidence < 1.0:
            raise ValueError("FilterConfig.still_confidence must be in (0, 1)")
        for name in ("parked_false_alarm", "manoeuvre_false_alarm", "jump_false_alarm"):
            if not 0.0 < getattr(self, name) < 1.0:
                raise ValueError(f"FilterConfig.{name} must be in (0, 1)")


class PoseFilter(Protocol):
    """What the tracker needs from a per-asset filter (swap it with ``filter_factory``)."""

    def predict(self, dt: float) -> None:
        """Advance the state by ``dt`` seconds (dt <= 0 does nothing)."""

    def update(self, measurement: PoseMeasurement) -> None:
        """Correct the state with one measured pose."""

    def update_projection(self, measurement: ProjectionMeasurement) -> None:
        """Correct the state with keypoint pixels (needs a heading: ``has_yaw``)."""

    @property
    def mean(self) -> np.ndarray:
        """(3,) x [m], y [m], yaw [rad] (NaN while the heading is unknown)."""

    @property
    def covariance(self) -> np.ndarray:
        """(3, 3) covariance of (x, y, yaw); yaw variance ``inf`` while the heading is unknown."""

    @property
    def velocity(self) -> np.ndarray:
        """(3,) vx [m/s], vy [m/s], yaw rate [rad/s]."""

    @property
    def has_yaw(self) -> bool:
        """True once a heading has been measured."""

    @property
    def stationary(self) -> bool:
        """True while the filter treats the asset as parked."""

    def turn_round(self) -> None:
        """Turn the heading by 180° (the other end is the front; needs ``has_yaw``)."""


@dataclass(frozen=True)
class BiasTest:
    """What the bias tests (module doc) found in one innovation: ``position`` / ``yaw``: a change
    of motion (or of the pose) to widen for; ``held``: a position jump no aircraft makes, not yet
    confirmed: the measurement is an outlier, not used; ``jump``: such a jump confirmed by the
    measurement after it: the pose widens, the velocity does not."""

    position: bool
    yaw: bool
    held: bool
    jump: bool


def decay_over(dt: float, tau: float) -> tuple[float, float]:
    """How a rate decaying with time constant ``tau`` [s] (e^(−s/τ)) acts over ``dt`` [s]: the
    distance it carries, per unit of rate (∫₀^dt e^(−s/τ) ds = τ·(1 − e^(−dt/τ)), s), and the factor
    the rate is left at (e^(−dt/τ)). ``tau`` 0: gone at once, (0, 0)."""
    if tau <= 0.0:
        return 0.0, 0.0
    factor = math.exp(-dt / tau)
    return tau * (1.0 - factor), factor


def _white_noise_q(dt: float, position_var: float, yaw_var: float) -> np.ndarray:
    """(6, 6) process noise of the state order [x, y, yaw, vx, vy, yaw_rate]."""
    q = np.zeros((6, 6))
    for axis, var in ((0, position_var), (1, position_var), (2, yaw_var)):
        block = Q_discrete_white_noise(dim=2, dt=dt, var=var)  # order (position, rate)
        index = [axis, axis + 3]
        q[np.ix_(index, index)] = block
    return q


class ConstantVelocityPoseFilter:
    """Constant-velocity + yaw-rate Kalman filter (filterpy) with a parked mode; see module doc.

    The update rules, the bias tests and the parked mode read the state through its layout: the
    pose (x, y, yaw) first, then the rates, ``speed_rows`` (the state rows of the translational
    rates) and ``yaw_rate_row``. A filter on another state layout (the unicycle's one signed
    speed: :class:`patriot.tracking.kinematic.KinematicPoseFilter`) sets those two and shares the
    rules.

    >>> f = ConstantVelocityPoseFilter(PoseMeasurement(10.0, 2.0, 0.5, np.eye(3) * 0.01))
    >>> f.predict(0.1); f.update(PoseMeasurement(10.1, 2.0, 0.5, np.eye(3) * 0.01))
    >>> bool(abs(f.mean[0] - 10.05) < 0.05)
    True
    """

    #: state rows of the translational rates (vx, vy) and of the yaw rate
    speed_rows: tuple[int, ...] = (3, 4)
    yaw_rate_row: int = 5

    def __init__(self, first: PoseMeasurement, config: FilterConfig | None = None) -> None:
        self.config = config or FilterConfig()
        cfg = self.config
        self._kf = KalmanFilter(dim_x=6, dim_z=3)
        self._kf.x = np.array([first.x, first.y, 0.0, 0.0, 0.0, 0.0])
        self._kf.P = np.zeros((6, 6))
        self._kf.P[:2, :2] = first.covariance[:2, :2]
        self._kf.P[3, 3] = self._kf.P[4, 4] = cfg.initial_speed_sigma_mps**2
        self._kf.P[2, 2] = 1.0
        self._kf.P[5, 5] = math.radians(cfg.initial_yaw_rate_sigma_dps) ** 2
        self._has_yaw = False
        if first.yaw_rad is not None:
            self._start_yaw(first.yaw_rad, first.covariance[2, 2])
        self._stationary = False
        self._still_s = 0.0
        self._still_updates = 0
        self._since_update_s = 0.0
        self._bias_position = np.zeros(2)
        self._bias_yaw = 0.0
        self._jump_held = False  # the last measurement's position was held as an outlier
        ewma_var = cfg.bias_ewma_alpha / (2.0 - cfg.bias_ewma_alpha)
        # (position, yaw) thresholds of the bias tests, for leaving the parked mode and for manoeuvres
        self._parked_gate = tuple(float(chi2.ppf(1 - cfg.parked_false_alarm, df) * ewma_var) for df in (2, 1))
        # a single innovation this far out is a manoeuvre at once (a turn starting at a keyframe)
        self._jump_gate = tuple(float(chi2.ppf(1 - cfg.jump_false_alarm, df)) for df in (2, 1))
        self._manoeuvre_gate = tuple(
            float(chi2.ppf(1 - cfg.manoeuvre_false_alarm, df) * ewma_var) for df in (2, 1)
        )
        # velocity "not significant": chi-square quantile for the number of rates tested
        self._still_gate = {df: float(chi2.ppf(cfg.still_confidence, df=df)) for df in (1, 2, 3)}

    # --- state -------------------------------------------------------------------------------
    @property
    def mean(self) -> np.ndarray:
        x = self._kf.x
        return np.array([x[0], x[1], x[2] if self._has_yaw else math.nan])

    @property
    def covariance(self) -> np.ndarray:
        cov = self._kf.P[:3, :3].copy()
        if not self._has_yaw:
            cov[2, :] = cov[:, 2] = 0.0
            cov[2, 2] = math.inf
        return cov

    @property
    def velocity(self) -> np.ndarray:
        v = self._kf.x[3:6].copy()
        if not self._has_yaw:
            v[2] = 0.0
        return v

    @property
    def has_yaw(self) -> bool:
        return self._has_yaw

    @property
    def stationary(self) -> bool:
        return self._stationary

    # --- predict / update --------------------------------------------------------------------
    def predict(self, dt: float) -> None:
        if dt <= 0.0:
            return
        cfg = self.config
        transition = np.eye(6)
        noise_scale = 1.0
        if self._stationary:
            travel, decay = decay_over(dt, cfg.velocity_decay_s)
            transition[0, 3] = transition[1, 4] = transition[2, 5] = travel
            transition[3, 3] = transition[4, 4] = transition[5, 5] = decay
            noise_scale = cfg.stationary_noise_scale
        else:
            transition[0, 3] = transition[1, 4] = transition[2, 5] = dt
        yaw_var = math.radians(cfg.yaw_accel_sigma_dps2 * noise_scale) ** 2 if self._has_yaw else 0.0
        q = _white_noise_q(dt, (cfg.accel_sigma_mps2 * noise_scale) ** 2, yaw_var)
        if not self._stationary and self._since_update_s > 0.0:  # coasting: the rates decay
            self._decay_rates(dt, transition, q)
        if not self._has_yaw:  # the yaw states are unused: keep them constant
            transition[2, 5] = 0.0
        self._kf.predict(F=transition, Q=q)
        self._kf.x[2] = wrap_rad(self._kf.x[2])
        self._since_update_s += dt

    def update(self, measurement: PoseMeasurement) -> None:
        cov = measurement.covariance
        if measurement.yaw_rad is not None and self._has_yaw:
            predicted_yaw = self._kf.x[2]
            yaw_on_branch = predicted_yaw + wrap_rad(measurement.yaw_rad - predicted_yaw)
            z, R = np.array([measurement.x, measurement.y, yaw_on_branch]), cov
        else:
            z, R = np.array([measurement.x, measurement.y]), cov[:2, :2]
        H = pose_rows(len(z), len(self._kf.x))
        # the bias tests run on the prior innovation, so a detected change already counts fully now
        innovation = z - H @ self._kf.x
        innovation_cov = H @ self._kf.P @ H.T + R
        test = self._bias_detected(innovation, innovation_cov)
        if test.held:  # a jump no aircraft makes, not confirmed yet: an outlier, not used
            self._after_update(False)
            return
        position_biased, yaw_biased = test.position, test.yaw
        if self._stationary and (position_biased or yaw_biased):
            self._leave_stationary(R)
        elif position_biased or yaw_biased:
            self._manoeuvre(R, position_biased, yaw_biased)
            self._widen_to_innovation(innovation, position_biased, yaw_biased, moved=not test.jump)
        self._linear_update(z, R, H)
        if measurement.yaw_rad is not None and not self._has_yaw:
            self._start_yaw(measurement.yaw_rad, cov[2, 2])
        self._kf.x[2] = wrap_rad(self._kf.x[2])
        self._after_update(position_biased or yaw_biased)

    def update_projection(self, measurement: ProjectionMeasurement) -> None:
        if not self._has_yaw:
            raise ValueError("update_projection: the filter has no heading yet")
        cfg = self.config
        innovation, innovation_cov, jacobian = projection_innovation(
            self._kf.x[:3], self._kf.P[:3, :3], measurement
        )
        # the correction an update would make, and its covariance while the model fits
        gain = self._kf.P[:3, :3] @ jacobian.T @ np.linalg.inv(innovation_cov)
        correction = gain @ innovation
        correction_cov = gain @ jacobian @ self._kf.P[:3, :3]
        correction_cov += np.eye(3) * 1e-12 * max(float(np.trace(correction_cov)), 1e-12)
        test = self._bias_detected(correction, correction_cov)
        if test.held:  # a jump no aircraft makes, not confirmed yet: an outlier, not used
            self._after_update(False)
            return
        position_biased, yaw_biased = test.position, test.yaw
        if self._stationary and (position_biased or yaw_biased):
            self._leave_stationary(correction_cov)
        elif position_biased or yaw_biased:
            self._manoeuvre(correction_cov, position_biased, yaw_biased)
            self._widen_to_innovation(correction, position_biased, yaw_biased, moved=not test.jump)
        prior_x, prior_P = self._kf.x.copy(), self._kf.P.copy()
        estimate = prior_x.copy()
        for _ in range(max(1, int(cfg.projection_iterations))):
            predicted, pose_jacobian = measurement.project(estimate[:3])
            residual = measurement.pixels - predicted
            weights = huber_weights(np.linalg.norm(residual, axis=1) / measurement.sigma_px, cfg.huber_k)
            noise = np.diag(np.repeat(measurement.sigma_px**2 / weights, 2))
            H = np.hstack([pose_jacobian, np.zeros((len(pose_jacobian), len(prior_x) - 3))])
            # filterpy's linear update of the projection linearized at ``estimate`` (iterated EKF)
            z = residual.reshape(-1) + pose_jacobian @ estimate[:3]
            self._kf.x, self._kf.P = prior_x.copy(), prior_P.copy()
            self._linear_update(z, noise, H)
            estimate = self._kf.x.copy()
        self._kf.x[2] = wrap_rad(self._kf.x[2])
        self._after_update(position_biased or yaw_biased)

    def _linear_update(self, z: np.ndarray, R: np.ndarray, H: np.ndarray) -> None:
        """filterpy's Kalman update of the state with a measurement ``z`` (m,) = H·s + noise (R).

        The only place the update touches the filterpy object: a filter on another state layout
        (pose first, rates after: :class:`patriot.tracking.kinematic.KinematicPoseFilter`) reuses
        every update rule above through it."""
        self._kf.update(z, R=R, H=H)

    def _after_update(self, changed: bool) -> None:
        """After a measurement: the coasting clock restarts; the parked test counts it."""
        elapsed, self._since_update_s = self._since_update_s, 0.0
        if not self._stationary:
            still = self._looks_still() and not changed
            self._still_s = self._still_s + elapsed if still else 0.0
            self._still_updates = self._still_updates + 1 if still else 0
            cfg = self.config
            if (
                self._still_s >= cfg.stationary_after_s
                and self._still_updates >= cfg.stationary_after_updates
            ):
                self._enter_stationary()

    # --- internals ---------------------------------------------------------------------------
    def _decay_rates(self, dt: float, transition: np.ndarray, q: np.ndarray) -> None:
        """Coasting (module doc): the (6, 6) ``transition`` and process noise ``q`` of a prediction
        by ``dt`` s with the speed and yaw rate decaying (time constants ``coast_*_decay_s``), the
        rate variance relaxing towards its initial spread (``initial_*_sigma``)."""
        cfg = self.config
        spread = (cfg.initial_speed_sigma_mps, cfg.initial_speed_sigma_mps)
        spread += (math.radians(cfg.initial_yaw_rate_sigma_dps),)
        taus = (cfg.coast_speed_decay_s, cfg.coast_speed_decay_s, cfg.coast_yaw_rate_decay_s)
        for axis, (tau, sigma) in enumerate(zip(taus, spread, strict=True)):
            if tau <= 0.0 or (axis == 2 and not self._has_yaw):
                continue
            transition[axis, axis + 3], decay = decay_over(dt, tau)
            transition[axis + 3, axis + 3] = decay
            q[axis + 3, axis + 3] += sigma**2 * (1.0 - decay**2)

    def turn_round(self) -> None:
        """Turn the heading by 180°, its uncertainty and the motion kept (a vehicle's front is
        the other end); nothing without a heading."""
        if self._has_yaw:
            self._kf.x[2] = wrap_rad(self._kf.x[2] + math.pi)

    def _start_yaw(self, yaw_rad: float, yaw_var: float) -> None:
        """Take the first measured heading as the yaw state (uncorrelated with the rest)."""
        P = self._kf.P
        P[2, :] = P[:, 2] = P[5, :] = P[:, 5] = 0.0
        P[2, 2] = yaw_var
        P[5, 5] = math.radians(self.config.initial_yaw_rate_sigma_dps) ** 2
        self._kf.x[2] = wrap_rad(yaw_rad)
        self._kf.x[5] = 0.0
        self._has_yaw = True

    def _bias_detected(self, innovation: np.ndarray, innovation_cov: np.ndarray) -> BiasTest:
        """The bias tests (module doc) on one prior innovation (m,) with covariance (m, m); a
        component that fires starts its average afresh."""
        alpha = self.config.bias_ewma_alpha
        chol = np.linalg.cholesky(innovation_cov[:2, :2])
        white_position = np.linalg.solve(chol, innovation[:2])
        distance2 = float(white_position @ white_position)
        beyond = distance2 > self._jump_gate[0]
        implausible = beyond and self._beyond_any_manoeuvre(innovation[:2], chol)
        # parked: a heading no aircraft turns to from rest in the time waits for a second one too
        suspect = implausible or (self._stationary and self._yaw_beyond_any_turn(innovation, innovation_cov))
        held = suspect and not self._jump_held
        self._jump_held = held
        if held:
            if not self._stationary:
                on_gate = white_position * math.sqrt(self._jump_gate[0] / distance2)
                self._bias_position = alpha * on_gate + (1.0 - alpha) * self._bias_position
            return BiasTest(position=False, yaw=False, held=True, jump=False)
        self._bias_position = alpha * white_position + (1.0 - alpha) * self._bias_position
        gate = self._parked_gate if self._stationary else self._manoeuvre_gate
        position_biased = (beyond and not self._stationary) or float(
            self._bias_position @ self._bias_position
        ) > gate[0]
        jump = not self._stationary
        yaw_biased = False
        if len(innovation) == 3:
            white_yaw = innovation[2] / math.sqrt(innovation_cov[2, 2])
            self._bias_yaw = alpha * white_yaw + (1.0 - alpha) * self._bias_yaw
            yaw_biased = self._bias_yaw**2 > gate[1] or (jump and white_yaw**2 > self._jump_gate[1])
        if position_biased:
            self._bias_position = np.zeros(2)
        if yaw_biased:
            self._bias_yaw = 0.0
        return BiasTest(position=position_biased, yaw=yaw_biased, held=False, jump=implausible)

    def _yaw_beyond_any_turn(self, innovation: np.ndarray, innovation_cov: np.ndarray) -> bool:
        """Whether the heading innovation (``innovation[2]``, rad) is beyond the jump gate even after
        the most an aircraft turns since the last measurement (``max_yaw_rate_dps`` × the time)."""
        if len(innovation) < 3:
            return False
        reach = math.radians(self.config.max_yaw_rate_dps) * max(self._since_update_s, 1e-3)
        rest = max(abs(float(innovation[2])) - reach, 0.0)
        return rest**2 / float(innovation_cov[2, 2]) > self._jump_gate[1]

    def _beyond_any_manoeuvre(self, miss: np.ndarray, chol: np.ndarray) -> bool:
        """Whether a position ``miss`` (2,) m is beyond the jump gate even after the largest
        change of motion an aircraft makes since the last measurement is taken off it
        (``max_speed_change_mps`` × the time, along the miss); ``chol``: the Cholesky factor of
        the miss's covariance. A track that coasted behind a turn may be metres behind it, and
        the measurement's own error adds to that: only what no manoeuvre explains is tested."""
        reach = self.config.max_speed_change_mps * max(self._since_update_s, 1e-3)
        length = float(np.linalg.norm(miss))
        if length <= reach:
            return False
        rest = np.linalg.solve(chol, miss * (1.0 - reach / length))
        return float(rest @ rest) > self._jump_gate[0]

    def _manoeuvre(self, measurement_cov: np.ndarray, position: bool, yaw: bool) -> None:
        """A moving asset changed its motion: widen the rate (and pose) uncertainty that is biased."""
        cfg = self.config
        P = self._kf.P
        if position:
            P[:2, :2] += measurement_cov[:2, :2]
            for row in self.speed_rows:
                P[row, row] += cfg.manoeuvre_speed_sigma_mps**2
        if yaw:
            P[2, 2] += measurement_cov[2, 2]
            P[self.yaw_rate_row, self.yaw_rate_row] += math.radians(cfg.manoeuvre_yaw_rate_sigma_dps) ** 2

    def _widen_to_innovation(
        self, innovation: np.ndarray, position: bool, yaw: bool, moved: bool = True
    ) -> None:
        """After a detected change, let the prior be as uncertain as the change it missed.

        A turn that starts between two frames leaves the prediction a few degrees off; widening
        only by the configured rate sigmas still averages that error into the pose (one frame of
        several degrees), so the pose and rate variances also grow by the innovation itself. A yaw
        jump larger than any aircraft turns in the time (``max_yaw_rate_dps`` × dt) is no turn
        but a correction (a precise, outline-refined heading after a stretch of biased network
        ones): the yaw variance grows, the yaw rate's does not, or the next biased heading would
        drag the track back (the built-in scenario's encdec AC102). A confirmed position jump no
        aircraft makes (``moved`` False, module doc) is such a correction too: the position
        variance grows, the velocity's does not.
        """
        P = self._kf.P
        dt = max(self._since_update_s, 1e-3)
        if position:
            P[:2, :2] += np.outer(innovation[:2], innovation[:2])
            if moved:
                self._widen_rates_to_miss(innovation[:2], dt)
        if yaw and len(innovation) == 3:
            P[2, 2] += innovation[2] ** 2
            if abs(innovation[2]) <= math.radians(self.config.max_yaw_rate_dps) * dt:
                P[self.yaw_rate_row, self.yaw_rate_row] += (innovation[2] / dt) ** 2

    def _widen_rates_to_miss(self, miss: np.ndarray, dt: float) -> None:
        """A position ``miss`` (2,) m over ``dt`` s widens each velocity's variance by its share."""
        P = self._kf.P
        P[3, 3] += (miss[0] / dt) ** 2
        P[4, 4] += (miss[1] / dt) ** 2

    # --- the parked mode (shared by every state layout: speed_rows, yaw_rate_row) -------------
    def _rate_rows(self) -> list[int]:
        """The state rows of the rates the parked test reads: the speeds, and the yaw rate once a
        heading is known."""
        return [*self.speed_rows, *((self.yaw_rate_row,) if self._has_yaw else ())]

    def _looks_still(self) -> bool:
        """Speed and yaw rate below the parked thresholds, or not significantly different from zero."""
        cfg = self.config
        rows = self._rate_rows()
        rates = self._kf.x[rows]
        significance = float(rates @ np.linalg.solve(self._kf.P[np.ix_(rows, rows)], rates))
        if significance < self._still_gate[rates.size]:
            return True
        speed = math.hypot(*self._kf.x[list(self.speed_rows)])
        yaw_rate = abs(math.degrees(self._kf.x[self.yaw_rate_row])) if self._has_yaw else 0.0
        return speed < cfg.stationary_speed_mps and yaw_rate < cfg.stationary_yaw_rate_dps

    def _enter_stationary(self) -> None:
        """Parked: zero the rates (small, uncorrelated uncertainty); the motion test starts afresh."""
        cfg = self.config
        P = self._kf.P
        rows = [*self.speed_rows, self.yaw_rate_row]
        self._kf.x[rows] = 0.0
        P[rows, :] = P[:, rows] = 0.0
        for row in self.speed_rows:
            P[row, row] = (cfg.stationary_speed_mps / 2.0) ** 2
        P[self.yaw_rate_row, self.yaw_rate_row] = math.radians(cfg.stationary_yaw_rate_dps / 2.0) ** 2
        self._stationary = True
        self._bias_position = np.zeros(2)
        self._bias_yaw = 0.0

    def _leave_stationary(self, measurement_cov: np.ndarray) -> None:
        """Back to moving: re-inflate the pose (by R: the running mean lags) and rate uncertainty."""
        cfg = self.config
        P = self._kf.P
        size = len(measurement_cov)
        P[:size, :size] += measurement_cov
        for row in self.speed_rows:
            P[row, row] += cfg.initial_speed_sigma_mps**2
        if self._has_yaw:
            P[self.yaw_rate_row, self.yaw_rate_row] += math.radians(cfg.initial_yaw_rate_sigma_dps) ** 2
        self._stationary = False
        self._still_s = 0.0
        self._still_updates = 0
