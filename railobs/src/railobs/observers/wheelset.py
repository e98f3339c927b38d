"""Paper 2's observers of the braked wheelset (plant B): ``pe-pi`` and ``disturbance-kf``.

Both correct the model's two uncertain frictions, the wheel-rail
``mu_WRI = mu_belief + Delta mu_WRI`` and the brake pads'
``mu_BU = mu_BU,nom (1 + Delta mu_BU)`` (relative), from the two measured
speeds ``y = [omega_W, omega_R]``.

``pe-pi`` (paper 2, eq. 3) runs the model open loop with the extra inputs

.. math::

    u_S = [\\Delta\\mu_{WRI}, \\Delta\\mu_{BU}]^T = L_{PE} \\, [dy; \\textstyle\\int dy\\,dt],
    \\qquad dy = y - \\hat y, \\quad L_{PE} \\in \\mathbb{R}^{2 \\times 4}

``disturbance-kf`` (paper 2, eq. 4) is an extended Kalman filter (filterpy's)
on the state augmented with the disturbances, whose dynamics are an
exponential regression ``d(x_S)/dt = -x_S / T_S``, with diagonal ``Q`` (4) and
``R`` (2). Both predict with the linearly implicit Euler step, L-stable on
the stiff slip mode.

Their standard deviations (:mod:`.uncertainty`): ``disturbance-kf`` reads the
speeds' and both corrections' from its covariance, scaled by its consistency;
``pe-pi`` has no covariance, so its speeds' are the running RMS of its output
error, its friction's comes from the share of friction the wheelset has used
lately, and its pad correction's it cannot tell (``inf``: never valid). The
creep force's follows from both along its partials, as in ``ekf-pe``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, cast

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from railobs.arrays import FloatArray
from railobs.config import bounds
from railobs.observers.adhesion import with_adhesion
from railobs.observers.base import Observer, ObserverSettings
from railobs.observers.radius import RadiusCalibration, WheelRadii, radius_correction_name
from railobs.observers.uncertainty import Consistency, FrictionConfidence, SensorNoise, Spread
from railobs.plants.base import Plant
from railobs.plants.braked_wheelset import (
    CONTACTS,
    INPUT_NAMES,
    STATE_NAMES,
    BrakedWheelsetParams,
    BrakedWheelsetPlant,
    brake_torque_nm,
    derivative,
    jacobian,
    wheelset_force,
)

CORE_NAMES = (
    *STATE_NAMES,
    "creep_force_wheelset_n",
    "mu_wheelset",
    "pad_friction_correction",
    "reference_speed_mps",
)
ESTIMATE_NAMES = with_adhesion(CORE_NAMES)
"""pe-pi's estimates: paper 2's, with the utilised adhesion."""


@dataclass(frozen=True)
class PePiTuning:
    """``L_PE``'s 8 gains: rows ``Delta mu_WRI``, ``Delta mu_BU``; columns ``dy``, ``int dy``.

    The defaults' signs are a braked wheelset's: a roller slower than modelled means more
    force at the rail (more pad friction, or more adhesion while the wheel slides); a wheel
    slower than modelled with the roller as modelled means less adhesion.
    """

    wheel_rail_gains: tuple[float, ...] = (0.02, -0.05, 0.02, -0.2)
    pad_gains: tuple[float, ...] = (-0.01, -0.1, -0.02, -0.5)
    mu_min: float = field(default=0.02, metadata=bounds(gt=0))
    mu_max: float = field(default=1.0, metadata=bounds(gt=0))

    TUNED: ClassVar[tuple[str, ...]] = ("wheel_rail_gains", "pad_gains")


@dataclass(frozen=True)
class DisturbanceKfTuning:
    """``Q`` (4), ``R`` (2) and the two time constants of the disturbance regression."""

    process_noise: tuple[float, ...] = (0.3, 0.003, 3e-3, 1e-2)
    """Diagonal of ``Q``: (rad/s)^2/s for the speeds, 1/s for the two disturbances
    (**assumed**). The speeds' is what the wheelset model leaves out: with each encoder sample
    taken once, their errors over the sweeps' cases were 0.6 of the sigma that (1, 0.01) gave
    (``sigma`` grows as ``q^(1/4)``); at (0.3, 0.003) the wheelset's and roller's speeds are
    covered on at least 0.98 of every wide case, and its force valid on a median 35-56 % of
    the ticks against 3-6 % (three seeds, design and wide). The pads' is what their friction
    does in a braking: it rises ~25 % towards standstill, at up to ``0.25 a / v_s`` ~ 0.025
    per second (``a`` ~ 1.2 m/s^2, ``v_s`` = 12 m/s), so a walk of ``sqrt(q T)`` must reach
    ~0.25 within the ~10 s the rise takes (``q`` ~ 6e-3/s; at 1e-3 the correction was 0.062
    off the rise below 12 m/s, at 1e-2 0.030). The rail's lets its correction move 0.12
    within its 5 s regression."""
    measurement_noise: tuple[float, ...] = (0.01, 0.001)
    """Diagonal of ``R``, (rad/s)^2."""
    wheel_rail_time_constant_s: float = field(default=5.0, metadata=bounds(gt=0))
    pad_time_constant_s: float = field(default=20.0, metadata=bounds(gt=0))
    initial_disturbance_variance: float = field(default=0.01, metadata=bounds(gt=0))
    mu_min: float = field(default=0.02, metadata=bounds(gt=0))
    mu_max: float = field(default=1.0, metadata=bounds(gt=0))

    TUNED: ClassVar[tuple[str, ...]] = (
        "process_noise",
        "measurement_noise",
        "wheel_rail_time_constant_s",
        "pad_time_constant_s",
    )


def _implicit_euler(x: FloatArray, rate: FloatArray, jac: FloatArray, dt_s: float) -> FloatArray:
    """``x + h (I - h J)^-1 f``: the linearly implicit Euler step, L-stable on the slip mode."""
    phi = np.linalg.inv(np.eye(x.shape[0]) - dt_s * jac)
    return np.asarray(x + dt_s * (phi @ rate), dtype=float)


class _WheelsetModel:
    """Plant B with corrected frictions: the part both observers share."""

    def __init__(
        self, params: BrakedWheelsetParams, mu_belief: float, mu_bounds: tuple[float, float]
    ) -> None:
        self.params = params
        self.mu_belief = mu_belief
        self.mu_bounds = mu_bounds
        self._pads = (math.nan, params)
        """The last pad correction asked for and its parameters (NaN: none yet)."""

    def normal_force_n(self) -> FloatArray:
        """The load of the wheelset's one contact (its two wheels'), N."""
        return np.array([2.0 * self.params.wheel_load_n])

    def mu(self, wheel_rail_correction: float) -> float:
        low, high = self.mu_bounds
        return min(max(self.mu_belief + wheel_rail_correction, low), high)

    def with_pads(self, pad_correction: float) -> BrakedWheelsetParams:
        """The parameters with the pads' friction corrected (the last correction's kept: a
        step asks for its prior's and its posterior's more than once each)."""
        if pad_correction != self._pads[0]:
            brake = self.params.brake
            nominal = brake.pad_friction_nominal * max(1.0 + pad_correction, 0.05)
            corrected = replace(brake, pad_friction_nominal=min(nominal, 0.99))
            self._pads = (pad_correction, replace(self.params, brake=corrected))
        return self._pads[1]

    def linearise(
        self, x: FloatArray, u: FloatArray, corrections: tuple[float, float]
    ) -> tuple[FloatArray, FloatArray]:
        """The speeds' rate and its Jacobian, with the frictions corrected."""
        params = self.with_pads(corrections[1])
        mu0 = np.array([self.mu(corrections[0])])
        return derivative(x, u, mu0, params), jacobian(x, u, mu0, params)

    def step(
        self, x: FloatArray, u: FloatArray, corrections: tuple[float, float], dt_s: float
    ) -> FloatArray:
        """Linearly implicit Euler step of the speeds."""
        rate, jac = self.linearise(x, u, corrections)
        return _implicit_euler(x, rate, jac, dt_s)

    def creep_force(self, x: FloatArray, wheel_rail_correction: float) -> float:
        return wheelset_force(x, self.mu(wheel_rail_correction), self.params)[0]

    def estimates(self, x: FloatArray, corrections: tuple[float, float]) -> FloatArray:
        return np.array(
            [
                x[0],
                x[1],
                self.creep_force(x, corrections[0]),
                self.mu(corrections[0]),
                corrections[1],
                self.params.roller_radius_m * x[1],
            ]
        )

    def edge_std(
        self, x: FloatArray, wheel_rail_correction: float, shift_mps: float, most: float
    ) -> float:
        """The friction's deviation from where the contact works (as ekf-mu's): the friction
        the force would need at a slip ``shift_mps`` nearer 0,
        ``mu + (|Fx| - |Fx(w')|) / |dFx/dmu0(w')|``, off the estimate by twice this (at most
        ``most``: a slip that may be 0 says nothing of the friction; 0 where that slip gives
        the force already). At the edge of adhesion a filter settles on the least friction
        that carries the force, while the wheel may be rolling well inside a higher one."""
        p = self.params
        mu = self.mu(wheel_rail_correction)
        slip = p.wheel_radius_m * float(x[0]) - p.roller_radius_m * float(x[1])
        nearer = math.copysign(max(abs(slip) - shift_mps, 0.0), slip)
        shifted = np.array([float(x[0]) + (nearer - slip) / p.wheel_radius_m, float(x[1])])
        there_n, _, _, there_d_mu0 = wheelset_force(shifted, mu, p)
        missing = abs(self.creep_force(x, wheel_rail_correction)) - abs(there_n)
        if missing <= 0.0:
            return 0.0
        return min(missing / max(abs(there_d_mu0), 1e-9) / 2.0, most)

    def force_partials(
        self, x: FloatArray, wheel_rail_correction: float
    ) -> tuple[FloatArray, float]:
        """``g = dFx/d(omega_W, omega_R)`` and ``dFx/dmu0`` of the creep force at ``x``."""
        p = self.params
        _, d_w, d_v, d_mu0 = wheelset_force(x, self.mu(wheel_rail_correction), p)
        g = np.array([p.wheel_radius_m * d_w, p.roller_radius_m * (d_v - d_w)])
        return g, d_mu0

    def std(
        self,
        x: FloatArray,
        corrections: tuple[float, float],
        speed_covariance: FloatArray,
        correction_std: tuple[float, float],
        edge_std: float = 0.0,
    ) -> FloatArray:
        """Each estimate's standard deviation, in :data:`ESTIMATE_NAMES` order (but the
        adhesion, which :class:`~railobs.observers.base.Observer` adds):
        ``sigma_F^2 = g P g^T + (dFx/dmu0 sigma_mu)^2``; the friction's with ``edge_std``
        (:meth:`edge_std`), which the force's leaves out: there the force is what the wheel's
        dynamics say it is, whichever friction carries it."""
        g, d_mu = self.force_partials(x, corrections[0])
        mu_std, pad_std = correction_std
        force_std = math.sqrt(float(g @ speed_covariance @ g) + (d_mu * mu_std) ** 2)
        speeds = np.sqrt(np.diag(speed_covariance))
        return np.array(
            [
                speeds[0],
                speeds[1],
                force_std,
                math.hypot(mu_std, edge_std),
                pad_std,
                self.params.roller_radius_m * speeds[1],
            ]
        )

    def disturbance_jacobian(
        self, x: FloatArray, u: FloatArray, corrections: tuple[float, float]
    ) -> FloatArray:
        """``d(dx/dt) / d[Delta mu_WRI, Delta mu_BU]`` (2 x 2)."""
        p = self.params
        d_mu = wheelset_force(x, self.mu(corrections[0]), p)[3]
        pads = self.with_pads(corrections[1])
        torque_per_unit = brake_torque_nm(float(x[0]), float(u[1]), pads) / max(
            1.0 + corrections[1], 0.05
        )
        return np.array(
            [
                [
                    -p.wheel_radius_m * d_mu / p.wheelset_inertia_kgm2,
                    -torque_per_unit / p.wheelset_inertia_kgm2,
                ],
                [p.roller_radius_m * d_mu / p.roller_inertia_kgm2, 0.0],
            ]
        )


class PePi(Observer):
    """Paper 2's parameter estimator with PI feedback."""

    name = "pe-pi"
    input_names = INPUT_NAMES
    measurement_names = STATE_NAMES
    estimate_names = ESTIMATE_NAMES
    snapshot_attributes = (
        *("x", "integral", "corrections", "_started"),
        *("_spread.mean_square", "_friction_confidence.state"),
    )

    def __init__(
        self,
        settings: ObserverSettings,
        params: BrakedWheelsetParams,
        tuning: PePiTuning,
        initial_speed_mps: float,
        initial_mu0: float,
    ) -> None:
        super().__init__(settings)
        if len(tuning.wheel_rail_gains) != 4 or len(tuning.pad_gains) != 4:
            raise ValueError("pe-pi: wheel_rail_gains and pad_gains need 4 values each")
        self.model = _WheelsetModel(params, initial_mu0, (tuning.mu_min, tuning.mu_max))
        self.gains = np.array([tuning.wheel_rail_gains, tuning.pad_gains])
        self.x = BrakedWheelsetPlant(params).initial_state(initial_speed_mps)
        self.integral = np.zeros(2)
        self.corrections = (0.0, 0.0)
        self._dt_s = settings.period_s
        self._started = False
        self._rates = np.zeros(2)
        self.wheel_load_n = params.wheel_load_n
        uncertainty = settings.uncertainty
        self._spread = Spread(
            np.full(2, uncertainty.speed_std_floor_mps), uncertainty.running_rms_time_s
        )
        self._friction_confidence = FrictionConfidence(
            np.array([initial_mu0]), uncertainty, returns_to_belief=False
        )

    def _predict(self, dt_s: float, inputs: FloatArray) -> None:
        before = self.x
        self.x = self.model.step(self.x, inputs, self.corrections, dt_s)
        self._rates = (self.x - before) / dt_s
        self._dt_s = dt_s

    def _measured_rates(self) -> FloatArray:
        return self._rates

    def _correct(self, measurements: FloatArray, usable: np.ndarray) -> tuple[FloatArray, float]:
        if not self._started and usable.all():
            # The model runs open loop: it starts from the first complete measurement, since
            # only the friction inputs could pull a wrong start back, and slowly.
            self.x, self._started = measurements.copy(), True
        dy = np.where(usable, measurements - self.x, 0.0)
        self.integral = self.integral + dy * self._dt_s
        u_s = self.gains @ np.concatenate((dy, self.integral))
        self.corrections = (float(u_s[0]), float(u_s[1]))
        self._spread.update(dy, usable, self._dt_s)
        _, d_mu = self.model.force_partials(self.x, self.corrections[0])
        mu = np.array([self.model.mu(self.corrections[0])])
        self._friction_confidence.update(
            np.array([d_mu / (2.0 * self.wheel_load_n)]), mu, self._dt_s
        )
        return dy[usable], float("nan")

    def _std(self) -> FloatArray:
        """The force error the output error shows is ``|g| sigma``, noise included."""
        speeds = self._spread.std
        g, d_mu = self.model.force_partials(self.x, self.corrections[0])
        mu = self._friction_confidence.std(
            np.array([self.model.mu(self.corrections[0])]),
            np.array([float(np.hypot(*(g * speeds)))]),
            np.array([d_mu]),
        )
        return self.model.std(
            self.x, self.corrections, np.diag(speeds**2), (float(mu[0]), math.inf)
        )

    def _estimates(self) -> FloatArray:
        return self.model.estimates(self.x, self.corrections)

    def _normal_forces_n(self) -> FloatArray:
        return self.model.normal_force_n()


class _AugmentedEkf(ExtendedKalmanFilter):  # type: ignore[misc]  # filterpy is untyped: Any
    """filterpy's EKF with the augmented wheelset model's prediction."""

    x: Any  # filterpy's own attributes, untyped there
    F: Any
    Q: Any

    def __init__(self, model: _WheelsetModel, tuning: DisturbanceKfTuning) -> None:
        super().__init__(dim_x=4, dim_z=2)
        self.model = model
        self.q_rate = np.diag(tuning.process_noise)
        self.decay_per_s = np.array(
            [1.0 / tuning.wheel_rail_time_constant_s, 1.0 / tuning.pad_time_constant_s]
        )
        self.dt_s = 0.0
        self.inputs = np.zeros(2)

    def predict_x(self, u: object = None) -> None:
        x, dt, inputs = self.x, self.dt_s, self.inputs
        corrections = (float(x[2]), float(x[3]))
        rate, speed_jacobian = self.model.linearise(x[:2], inputs, corrections)
        speeds = _implicit_euler(x[:2], rate, speed_jacobian, dt)
        decay = 1.0 / (1.0 + dt * self.decay_per_s)  # implicit Euler of -x_S / T_S
        jac = np.zeros((4, 4))
        jac[:2, :2] = speed_jacobian
        jac[:2, 2:] = self.model.disturbance_jacobian(x[:2], inputs, corrections)
        jac[2, 2], jac[3, 3] = -self.decay_per_s
        self.F = np.linalg.inv(np.eye(4) - dt * jac)
        self.x = np.concatenate((speeds, x[2:] * decay))
        self.Q = self.F @ (self.q_rate * dt) @ self.F.T


class DisturbanceKf(Observer):
    """Paper 2's disturbance observer: an EKF on speeds and friction disturbances."""

    name = "disturbance-kf"
    input_names = INPUT_NAMES
    measurement_names = STATE_NAMES
    estimate_names = with_adhesion((*CORE_NAMES, *map(radius_correction_name, CONTACTS)))
    _H = np.hstack([np.eye(2), np.zeros((2, 2))])

    def __init__(
        self,
        settings: ObserverSettings,
        params: BrakedWheelsetParams,
        tuning: DisturbanceKfTuning,
        initial_speed_mps: float,
        initial_mu0: float,
    ) -> None:
        super().__init__(settings)
        if len(tuning.process_noise) != 4 or len(tuning.measurement_noise) != 2:
            raise ValueError("disturbance-kf: process_noise needs 4 values, measurement_noise 2")
        self.model = _WheelsetModel(params, initial_mu0, (tuning.mu_min, tuning.mu_max))
        self.ekf = _AugmentedEkf(self.model, tuning)
        self.ekf.x = np.concatenate(
            (BrakedWheelsetPlant(params).initial_state(initial_speed_mps), [0.0, 0.0])
        )
        self.ekf.P = np.diag(
            [0.01, 0.01, tuning.initial_disturbance_variance, tuning.initial_disturbance_variance]
        )
        self._sensor_noise = SensorNoise(
            np.array(tuning.measurement_noise), settings.uncertainty.usual_innovation_time_s
        )
        self.ekf.R = np.diag(self._sensor_noise.variance)
        self._rates = np.zeros(2)
        self.wheel_load_n = params.wheel_load_n
        self._consistency = Consistency(2, settings.uncertainty)
        self._friction_confidence = FrictionConfidence(
            np.array([initial_mu0]), settings.uncertainty, returns_to_belief=False
        )
        self._dt_s = settings.period_s
        self._radii_learnt = WheelRadii(
            (0,), params.wheel_radius_m, settings.radius, settings.uncertainty.wheel_radius_std_rel
        )
        self._radius = self._radii_learnt.calibration

    @property
    def learnt_radii(self) -> tuple[tuple[str, ...], RadiusCalibration]:
        return CONTACTS, self._radius

    def restart(self) -> None:
        """As every observer's, but the wheelset's radius learnt so far is kept."""
        kept = self._radius.state
        super().restart()
        self._radius.state = kept

    def _predict(self, dt_s: float, inputs: FloatArray) -> None:
        before = self.ekf.x[:2].copy()
        self.ekf.dt_s, self.ekf.inputs = dt_s, inputs
        self._dt_s = dt_s
        self.ekf.predict()
        self._rates = (self.ekf.x[:2] - before) / dt_s

    def _measured_rates(self) -> FloatArray:
        return self._rates

    def _correct(self, measurements: FloatArray, usable: np.ndarray) -> tuple[FloatArray, float]:
        """The filter's update with each new sample of the speeds (the wheelset's at the
        model's radius, after learning that radius from this step's samples:
        :meth:`_calibrate_radius`), and ``R`` the encoders' noise as learnt from their samples
        (:class:`~railobs.observers.uncertainty.SensorNoise`, at least ``measurement_noise``:
        at five times the noise it assumes, its wheelset speed was beyond 3 sigma on up to 5.6 %
        of its valid ticks). A sample held over the filter's later steps is not measured again:
        updated with it at each step (at 500 Hz on 100 Hz encoders, five times), the filter
        took one sample's noise for five independent ones' and its ``P`` shrank to match, while
        the later steps' near-zero innovations hid that from its consistency; at five times the
        encoders' noise, 1.8 % of the valid speeds lay beyond 3 sigma. The consistency's
        running means step by the time since the sample before."""
        self._calibrate_radius(measurements, usable)
        measurements = self._radii_learnt.at_model_radius(measurements)
        self._sensor_noise.update(measurements, self.measurement_ages_s, usable, self._dt_s)
        self.ekf.R = np.diag(self._sensor_noise.variance)
        innovation = (measurements - self.ekf.x[:2])[usable]
        new, gaps_s = self.new_samples()
        fresh = usable & new
        nis = math.nan
        if fresh.any():
            h = self._H[fresh]
            r = self.ekf.R[np.ix_(fresh, fresh)]
            self.ekf.update(measurements[fresh], HJacobian=lambda _x: h, Hx=lambda x: h @ x, R=r)
            taken = np.asarray(self.ekf.y, dtype=float)
            nis = float(taken @ np.linalg.solve(self.ekf.S, taken))
            innovations, variances = np.zeros(2), np.ones(2)
            innovations[fresh], variances[fresh] = taken, np.diag(self.ekf.S)
            self._consistency.update(innovations, variances, fresh, float(gaps_s[fresh].max()))
        x, correction = self.ekf.x, float(self.ekf.x[2])
        _, d_mu = self.model.force_partials(x[:2], correction)
        self._friction_confidence.update(
            np.array([d_mu / (2.0 * self.wheel_load_n)]),
            np.array([self.model.mu(correction)]),
            self._dt_s,
        )
        return innovation, nis

    def _calibrate_radius(self, measurements: FloatArray, usable: np.ndarray) -> None:
        """The wheelset's radius against the roller's, while it rolls freely
        (:mod:`~railobs.observers.radius`): the force its brake and inertia leave to the
        contact, ``(-tau_B - J_W domega_R/dt r_R / r_W) / r_W``, the wheelset accelerating
        with the roller it rolls on."""
        if not usable[1]:
            return
        p = self.model.params
        wheel, roller = float(measurements[0]), float(measurements[1])
        v = p.roller_radius_m * roller
        rolling = np.array([v / p.wheel_radius_m, roller])
        slope = wheelset_force(rolling, self.model.mu(0.0), p)[1]
        brake = brake_torque_nm(wheel, float(self.ekf.inputs[1]), p)
        wheel_rate = float(self._rates[1]) * p.roller_radius_m / p.wheel_radius_m
        force = (-brake - p.wheelset_inertia_kgm2 * wheel_rate) / p.wheel_radius_m
        noise = np.diag(self.ekf.R)
        variance = noise[0] / max(wheel * wheel, 1e-12) + noise[1] / max(roller * roller, 1e-12)
        saturated = self.model.mu_bounds[0] * self.model.normal_force_n()
        self._radii_learnt.take(
            v,
            measurements,
            usable,
            self.new_samples(),
            np.array([force]),
            (slope, saturated),
            lambda: np.array([variance]),
        )

    def _estimates(self) -> FloatArray:
        """The wheelset's own speed (the filter's, at the model's radius, over ``1 + c``)."""
        x: FloatArray = self.ekf.x
        values = self.model.estimates(x[:2], (float(x[2]), float(x[3])))
        values[0] /= float(self._radius.scale[0])
        return np.append(values, self._radius.correction)

    def _normal_forces_n(self) -> FloatArray:
        return self.model.normal_force_n()

    def _settled(self) -> bool:
        return self._consistency.settled

    def _std(self) -> FloatArray:
        """From ``P`` scaled by the consistency, the speeds' with the output error that is not
        noise; the friction's at least what the share of friction used lately allows (the
        filter's ``Q`` lets its friction variance grow by 3e-3 per second where the friction
        is not observable, slower than a track's friction changes). The radius correction's
        ``sigma_c`` is a slip velocity's, ``r_W omega sigma_c``: the force at a friction moves
        by ``|dFx/domega| omega sigma_c``, and the friction that carries the same force by that
        over ``|dFx/dmu0|`` (at most ``sigma_prior``)."""
        x: FloatArray = self.ekf.x
        p = self.ekf.P * self._consistency.factor**2
        corrections = (float(x[2]), float(x[3]))
        excess = self._consistency.excess
        g, d_mu = self.model.force_partials(x[:2], corrections[0])
        seen = self._friction_confidence.std(
            np.array([self.model.mu(corrections[0])]),
            np.array([float(np.hypot(*(g * excess)))]),
            np.array([d_mu]),
        )
        mu_std = max(math.sqrt(float(p[2, 2])), float(seen[0]))
        speeds = p[:2, :2] + np.diag(excess**2)
        slip_std_mps = math.hypot(
            self.model.params.wheel_radius_m * math.sqrt(float(speeds[0, 0])),
            self.model.params.roller_radius_m * math.sqrt(float(speeds[1, 1])),
        )
        prior = self.settings.uncertainty.mu_prior_std
        edge = self.model.edge_std(x[:2], corrections[0], 2.0 * slip_std_mps, prior)
        pad_std = math.sqrt(float(p[3, 3]))
        radius_std = float(self._radius.std[0])
        slip_force = abs(float(g[0] * x[0]) * radius_std)
        mu_std = math.hypot(mu_std, min(slip_force / max(abs(d_mu), 1e-9), prior))
        sigma = self.model.std(x[:2], corrections, speeds, (mu_std, pad_std), edge)
        scale = float(self._radius.scale[0])
        sigma[0] = math.hypot(sigma[0] / scale, abs(float(x[0])) / scale * radius_std)
        sigma[2] = math.hypot(sigma[2], slip_force)
        return np.append(sigma, radius_std)

    def _snapshot(self) -> object:
        extra = (
            self._consistency.state,
            self._friction_confidence.state,
            self._radius.state,
            self._sensor_noise.state,
        )
        return self.ekf.x.copy(), self.ekf.P.copy(), extra  # filterpy updates in place

    def _restore(self, snapshot: object) -> None:
        self.ekf.x, self.ekf.P, extra = cast(tuple[Any, ...], snapshot)
        (
            self._consistency.state,
            self._friction_confidence.state,
            self._radius.state,
            self._sensor_noise.state,
        ) = extra
        self.ekf.R = np.diag(self._sensor_noise.variance)


def _params_of(plant: Plant, observer: str) -> BrakedWheelsetParams:
    if not isinstance(plant, BrakedWheelsetPlant):
        raise TypeError(f"{observer} observes the braked wheelset (plant B) only")
    return plant.params


def build_pe_pi(
    settings: ObserverSettings,
    plant: Plant,
    tuning: PePiTuning,
    initial_speed_mps: float,
    initial_mu0: float,
) -> PePi:
    return PePi(settings, _params_of(plant, "pe-pi"), tuning, initial_speed_mps, initial_mu0)


def build_disturbance_kf(
    settings: ObserverSettings,
    plant: Plant,
    tuning: DisturbanceKfTuning,
    initial_speed_mps: float,
    initial_mu0: float,
) -> DisturbanceKf:
    return DisturbanceKf(
        settings, _params_of(plant, "disturbance-kf"), tuning, initial_speed_mps, initial_mu0
    )
