"""A pose filter whose heading is the direction of travel: the unicycle (CTRV) model, on filterpy's EKF.

State ``s = [x, y, yaw, speed, yaw_rate]`` in (m, m, rad, m/s, rad/s), deck frame (SPEC 1). The
asset moves along its heading: velocity = speed · (cos yaw, sin yaw). The speed is signed, so an
aircraft pushed back by a tractor (tail first) is a negative speed, not a heading turned by 180°.
Over a step the heading turns by ``yaw_rate · dt`` and the position follows the circular arc of
that turn (constant turn rate and velocity, CTRV), in the closed form that holds at any rate:

    Δ(x, y) = speed · dt · sinc(Δyaw / 2) · (cos, sin)(yaw + Δyaw / 2),  Δyaw = yaw_rate · dt

(``sinc(u) = sin u / u``, numpy's ``np.sinc(u / π)``), with its analytic Jacobian for the
covariance (:func:`unicycle_step`). Process noise: white acceleration along the heading and white
yaw acceleration (``filterpy.common.Q_discrete_white_noise``), and a small white lateral drift
(``lateral_sigma_mps``) for what the model leaves out (the measured reference point is not the
point that moves exactly along the heading, e.g. the main gear, and a turn starts at some instant
between two frames). A pose measured with its heading gets a wider drift across the heading
(``crab_sigma_mps``, added to the prior's position covariance before the update): where both
the heading and the path are measured, the two may disagree (a reference point off the pivot,
a keyframed motion that slides) and each is taken as measured; where the heading is not
measured (positions alone, the keypoint update, coasting) the heading is the direction of travel.

Every rule of :class:`patriot.tracking.filters.ConstantVelocityPoseFilter` applies unchanged (this
class inherits its updates, bias tests and the parked test): the parked mode decays speed and yaw
rate with ``velocity_decay_s`` and scales the process noise, a detected change of motion widens
the speed and yaw-rate uncertainty, and coasting decays the yaw rate (``coast_yaw_rate_decay_s``)
and the speed (``coast_speed_decay_s``): a rate decaying with time constant τ turns the heading by
``rate · τ · (1 − e^(−dt/τ))`` over ``dt``, and the position follows the arc of that turn. Only what
depends on the state layout is written here: the prediction, the EKF update, the state rows of the
rates (``speed_rows``, ``yaw_rate_row``: the parked mode is the constant-velocity filter's own) and
how a position miss widens the speed and heading. The heading is needed from the first measurement (a
filter without one has no direction to move in: use the constant-velocity filter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import ExtendedKalmanFilter

from patriot.records import wrap_rad
from patriot.tracking.filters import ConstantVelocityPoseFilter, FilterConfig, decay_over
from patriot.tracking.measurements import PoseMeasurement

SPEED, YAW_RATE = 3, 4  # indices of the rates in the state


@dataclass(frozen=True)
class UnicycleStep:
    """How one prediction integrates the rates: the heading turns by ``yaw_rate · turn_s``, the
    position travels ``speed · travel_s`` along the arc of that turn, then speed and yaw rate are
    scaled by ``speed_factor`` and ``yaw_rate_factor`` (1, 1 and dt, dt: the plain CTRV step; a rate
    decaying with time constant τ over dt: τ·(1 − e^(−dt/τ)) and e^(−dt/τ))."""

    travel_s: float
    turn_s: float
    speed_factor: float = 1.0
    yaw_rate_factor: float = 1.0


def _sinc_and_slope(u: float) -> tuple[float, float]:
    """sin(u)/u and its derivative (u cos u − sin u)/u², by their series near 0."""
    if abs(u) < 1e-4:
        return 1.0 - u * u / 6.0, -u / 3.0
    return math.sin(u) / u, (u * math.cos(u) - math.sin(u)) / (u * u)


def unicycle_step(state: np.ndarray, step: UnicycleStep) -> tuple[np.ndarray, np.ndarray]:
    """The state (5,) after ``step`` and the Jacobian d new state / d state (5, 5) (module doc)."""
    x, y, yaw, speed, yaw_rate = (float(v) for v in state)
    half = 0.5 * yaw_rate * step.turn_s
    sinc, slope = _sinc_and_slope(half)
    mid = yaw + half
    c, s = math.cos(mid), math.sin(mid)
    length = speed * step.travel_s
    dx, dy = length * sinc * c, length * sinc * s
    new = np.array(
        [
            x + dx,
            y + dy,
            wrap_rad(yaw + yaw_rate * step.turn_s),
            speed * step.speed_factor,
            yaw_rate * step.yaw_rate_factor,
        ]
    )
    jacobian = np.eye(5)
    jacobian[0, 2], jacobian[1, 2] = -dy, dx
    jacobian[0, SPEED], jacobian[1, SPEED] = step.travel_s * sinc * c, step.travel_s * sinc * s
    d_half = 0.5 * step.turn_s  # d half / d yaw_rate, = d mid / d yaw_rate
    jacobian[0, YAW_RATE] = length * d_half * (slope * c - sinc * s)
    jacobian[1, YAW_RATE] = length * d_half * (slope * s + sinc * c)
    jacobian[2, YAW_RATE] = step.turn_s
    jacobian[SPEED, SPEED] = step.speed_factor
    jacobian[YAW_RATE, YAW_RATE] = step.yaw_rate_factor
    return new, jacobian


def unicycle_noise(
    dt: float, yaw: float, accel_var: float, yaw_accel_var: float, lateral_var: float
) -> np.ndarray:
    """(5, 5) process noise over ``dt`` s at heading ``yaw`` rad: white acceleration along the heading
    (variance ``accel_var`` (m/s²)²), white yaw acceleration (``yaw_accel_var`` (rad/s²)²) and a
    white lateral drift (``lateral_var`` (m/s)² per s of position variance across the heading)."""
    q = np.zeros((5, 5))
    along = Q_discrete_white_noise(dim=2, dt=dt, var=accel_var)  # (distance along, speed)
    turn = Q_discrete_white_noise(dim=2, dt=dt, var=yaw_accel_var)  # (yaw, yaw rate)
    heading = np.array([math.cos(yaw), math.sin(yaw)])
    normal = np.array([-heading[1], heading[0]])
    q[:2, :2] = along[0, 0] * np.outer(heading, heading) + lateral_var * dt * np.outer(normal, normal)
    q[:2, SPEED] = q[SPEED, :2] = along[0, 1] * heading
    q[SPEED, SPEED] = along[1, 1]
    q[np.ix_([2, YAW_RATE], [2, YAW_RATE])] = turn
    return q


def _coasted(dt: float, tau: float) -> tuple[float, float]:
    """(integral, factor) of a rate over ``dt`` s while coasting: decaying with time constant
    ``tau`` (:func:`~patriot.tracking.filters.decay_over`), or kept (tau 0)."""
    return (dt, 1.0) if tau <= 0.0 else decay_over(dt, tau)


class _UnicycleEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the unicycle's state prediction (``F`` is set to its Jacobian first)."""

    step: UnicycleStep = UnicycleStep(0.0, 0.0)

    def predict_x(self, u: object = 0) -> None:
        self.x, _ = unicycle_step(self.x, self.step)


class KinematicPoseFilter(ConstantVelocityPoseFilter):
    """Unicycle (CTRV) EKF with the parked mode of :class:`ConstantVelocityPoseFilter`; module doc.

    >>> f = KinematicPoseFilter(PoseMeasurement(10.0, 2.0, 0.0, np.eye(3) * 0.01))
    >>> for k in range(1, 11):
    ...     f.predict(0.1); f.update(PoseMeasurement(10.0 - 0.2 * k, 2.0, 0.0, np.eye(3) * 0.01))
    >>> bool(f.velocity[0] < -1.0 and abs(f.mean[2]) < 0.05)  # pushed back: negative speed, same heading
    True
    """

    speed_rows = (SPEED,)
    yaw_rate_row = YAW_RATE

    def __init__(self, first: PoseMeasurement, config: FilterConfig | None = None) -> None:
        if first.yaw_rad is None:
            raise ValueError("KinematicPoseFilter needs a heading in its first measurement")
        super().__init__(first, config)
        cfg = self.config
        kf = _UnicycleEKF(dim_x=5, dim_z=3)
        kf.x = np.array([first.x, first.y, wrap_rad(first.yaw_rad), 0.0, 0.0])
        kf.P = np.zeros((5, 5))
        kf.P[:3, :3] = first.covariance
        kf.P[SPEED, SPEED] = cfg.initial_speed_sigma_mps**2
        kf.P[YAW_RATE, YAW_RATE] = math.radians(cfg.initial_yaw_rate_sigma_dps) ** 2
        self._kf = kf

    @classmethod
    def continued_from(cls, track: ConstantVelocityPoseFilter) -> KinematicPoseFilter:
        """This filter continuing a constant-velocity ``track`` that has a heading: its pose and
        pose covariance, its velocity as the signed speed along the heading (and that speed's
        variance, the velocity's along the heading), its yaw rate and the rate's variance."""
        if not track.has_yaw:
            raise ValueError("KinematicPoseFilter.continued_from needs a track with a heading")
        state, P = track._kf.x, track._kf.P  # the constant-velocity layout: x, y, yaw, vx, vy, yaw rate
        yaw = float(wrap_rad(state[2]))
        new = cls(PoseMeasurement(float(state[0]), float(state[1]), yaw, P[:3, :3].copy()), track.config)
        along = np.array([math.cos(yaw), math.sin(yaw)])
        new._kf.x[SPEED] = float(along @ state[3:5])
        new._kf.x[YAW_RATE] = float(state[5])
        new._kf.P[SPEED, SPEED] = float(along @ P[3:5, 3:5] @ along)
        new._kf.P[YAW_RATE, YAW_RATE] = float(P[5, 5])
        return new

    @property
    def velocity(self) -> np.ndarray:
        _, _, yaw, speed, yaw_rate = self._kf.x
        return np.array([speed * math.cos(yaw), speed * math.sin(yaw), yaw_rate])

    @property
    def speed(self) -> float:
        """Signed speed along the heading, m/s (negative: moving tail first)."""
        return float(self._kf.x[SPEED])

    def turn_round(self) -> None:
        """Turn the heading by 180° and the signed speed with it: the same motion, the other end
        in front (the speed's covariance terms change sign with it)."""
        kf = self._kf
        kf.x[2] = wrap_rad(kf.x[2] + math.pi)
        kf.x[SPEED] = -kf.x[SPEED]
        kf.P[SPEED, :] *= -1.0
        kf.P[:, SPEED] *= -1.0

    def predict(self, dt: float) -> None:
        if dt <= 0.0:
            return
        cfg = self.config
        kf = self._kf
        noise_scale = 1.0
        if self._stationary:
            travel, factor = decay_over(dt, cfg.velocity_decay_s)
            step = UnicycleStep(travel, travel, factor, factor)
            noise_scale = cfg.stationary_noise_scale
        elif self._since_update_s > 0.0:  # coasting: the rates decay (module doc)
            travel, speed_factor = _coasted(dt, cfg.coast_speed_decay_s)
            turn, yaw_rate_factor = _coasted(dt, cfg.coast_yaw_rate_decay_s)
            step = UnicycleStep(travel, turn, speed_factor, yaw_rate_factor)
        else:
            step = UnicycleStep(dt, dt)
        q = unicycle_noise(
            dt,
            float(kf.x[2]),
            (cfg.accel_sigma_mps2 * noise_scale) ** 2,
            math.radians(cfg.yaw_accel_sigma_dps2 * noise_scale) ** 2,
            (cfg.lateral_sigma_mps * noise_scale) ** 2,
        )
        if not self._stationary and self._since_update_s > 0.0:
            # the decaying rates' variance relaxes towards its initial spread (Gauss–Markov)
            spread = (cfg.initial_speed_sigma_mps, math.radians(cfg.initial_yaw_rate_sigma_dps))
            for index, factor, sigma in zip(
                (SPEED, YAW_RATE), (step.speed_factor, step.yaw_rate_factor), spread, strict=True
            ):
                q[index, index] += sigma**2 * (1.0 - factor**2)
        _, kf.F = unicycle_step(kf.x, step)
        kf.Q = q
        kf.step = step
        kf.predict()
        self._since_update_s += dt

    def update(self, measurement: PoseMeasurement) -> None:
        if measurement.yaw_rad is not None:  # a measured heading may be off the path (module doc)
            self._kf.P[:2, :2] += self._crab_noise()
        super().update(measurement)

    def _crab_noise(self) -> np.ndarray:
        """(2, 2) position variance across the heading allowed since the last measurement."""
        yaw = float(self._kf.x[2])
        normal = np.array([-math.sin(yaw), math.cos(yaw)])
        scale = self.config.stationary_noise_scale if self._stationary else 1.0
        return (self.config.crab_sigma_mps * scale) ** 2 * self._since_update_s * np.outer(normal, normal)

    def _linear_update(self, z: np.ndarray, R: np.ndarray, H: np.ndarray) -> None:
        self._kf.update(z, HJacobian=lambda _: H, Hx=lambda state: H @ state, R=R)

    def _manoeuvre(self, measurement_cov: np.ndarray, position: bool, yaw: bool) -> None:
        super()._manoeuvre(measurement_cov, position, yaw)
        if position:  # a biased position may be a turn the heading has not shown (unmeasured)
            self._kf.P[YAW_RATE, YAW_RATE] += math.radians(self.config.manoeuvre_yaw_rate_sigma_dps) ** 2

    def _widen_to_innovation(
        self, innovation: np.ndarray, position: bool, yaw: bool, moved: bool = True
    ) -> None:
        # in the unicycle a position miss is a heading miss too: the pose's heading widens by the
        # measured heading's miss as well (and the yaw rate by it, within what an aircraft turns)
        super()._widen_to_innovation(innovation, position, yaw or (position and moved), moved)

    def _widen_rates_to_miss(self, miss: np.ndarray, dt: float) -> None:
        """The speed's variance grows by the whole miss; across the heading, the miss is a heading
        error: the one it takes over the step's travel, at most the turn an aircraft makes in the
        time (``max_yaw_rate_dps``)."""
        P = self._kf.P
        P[SPEED, SPEED] += float(miss @ miss) / dt**2
        yaw = self._kf.x[2]
        across = abs(float(miss[1] * math.cos(yaw) - miss[0] * math.sin(yaw)))
        travel = abs(self._kf.x[SPEED]) * dt
        most = math.radians(self.config.max_yaw_rate_dps) * dt
        P[2, 2] += most**2 if across >= most * travel else (across / travel) ** 2
