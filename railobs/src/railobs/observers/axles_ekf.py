"""``axles-ekf``: the vehicle speed from all four axles of plant D, each axle's slip, creep
force and friction, the train's mass and the accelerometer's bias.

What each axle tells, whatever the others do:

- **Its creep force**, from a linear Kalman filter on ``x_k = [omega_k, alpha_k]``, the
  axle's speed and acceleration (the acceleration a random walk, ``E[nu^2] = q_alpha``),
  measuring ``omega_k``:

  .. math::

      F_k = (n_g T_k - J \\alpha_k) / R .

- **The vehicle's speed, while it rolls**: ``R omega_k = v + v_r``, ``v_r`` its creep
  (``sigma_slip``, a bias over ``creep_memory_s``, not noise).

The vehicle, an EKF on ``x_v = [v, theta, g_s, b]``: ``theta = M_0 / M`` the nominal mass
over the true one, ``g_s`` the grade's pull (``g sin(grade)``, and whatever the running
resistance's model misses), ``b`` the accelerometer's bias, each a random walk:

.. math::

    \\dot v = \\theta (\\textstyle\\sum_k F_k - F_R(v)) / M_0 - g_s     \\text{(the force model)}

    \\dot v = a_m - b - g_s                                     \\text{(with an accelerometer)}

An accelerometer on the body reads the specific force, ``a_m = dv/dt + g sin(grade) + b``:
with one, the speed follows its reading, and ``a_m = theta (sum F - F_R) / M_0 + b`` is a
measurement that teaches the mass and the bias; without one, the speed follows the force
model, and the bias is not known (its estimate is flagged not valid).

**Which axles say the vehicle's speed.** An axle's speed is taken only while

1. its acceleration has kept step with the vehicle's, ``|R alpha_k - dv/dt|`` within
   ``3 sigma + slack``, for ``rolling_s`` (a wheel sliding away or recovering moves
   tens of times faster than the train);
2. its innovation passes a chi-square test, ``nu_k^2 <= chi2_1(1 - p_fa) S_k``
   (``p_fa = gate_false_alarm``: 10.8 at 1e-3);
3. it is not ahead of the estimate in the direction of its force by more than its creep's
   ``3 sigma`` (a slipping axle is ahead in traction, behind in braking);
4. while the speed is not known (its ``sigma`` beyond a valid one's), it is the axle
   furthest behind in the direction of the force (in braking the fastest: a slid axle
   cannot tell a speed that has drifted towards it).

When an axle leaves (a slide taking off) the ticks it got in before it was seen may have
moved the speed by what it moved it over the last ``rolling_s``: that is added to the
speed's variance. No axle's speed is ever compared with a threshold drawn from a scenario.

**Each axle's friction** is known where the axle slides: the steady LuGre law,
``|F_k| / F_z,k = mu_0 (A + (1 - A) e^{-(|v_r| / v_s)^gamma}) + sigma_2 |v_r|`` (P3-7,
P3-8 lumped, ``A = A(mu_0)`` Polach's), solved for ``mu_0``. It is observable while the
axle slides by more than ``3 sigma`` of its slip velocity and its slip is known; elsewhere
it holds its last value, flagged not observable. The utilised adhesion ``|F_k| / F_z,k``,
a lower bound on the friction, is published beside it with its own ``sigma``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

from railobs.arrays import FloatArray
from railobs.config import bounds
from railobs.contact.polach import full_scale_coefficients
from railobs.observers.adhesion import with_adhesion
from railobs.observers.base import Observer, ObserverSettings
from railobs.observers.uncertainty import (
    TorqueStepLag,
    mass_ratio_std,
    running_mean_weight,
    std_limits,
)
from railobs.plants.base import Plant
from railobs.plants.channels import ACCELEROMETER_CHANNEL, RADAR_CHANNEL
from railobs.plants.four_axle import AXLES, CONTACTS, FourAxleParams, FourAxlePlant

GATE_SIGMA = 3.0
"""How many standard deviations a rolling axle's acceleration and creep may be off."""
SPEED_NAMES = tuple(f"omega_{c}_radps" for c in CONTACTS)
TORQUE_NAMES = tuple(f"motor_torque_{c}_nm" for c in CONTACTS)
SLIPS = slice(4 + AXLES, 4 + 2 * AXLES)
"""Where the axles' slip velocities lie among the estimates."""
FRICTION_ITERATIONS = 4
"""Fixed-point steps of the friction's inversion (``A(mu_0)`` varies only above 0.3)."""
SENSOR_PERIOD_S = 0.01
"""The axle speed sensors' period (100 Hz) in the axle filters' bandwidth (the tuning's
``wheel_acceleration_walk``)."""


@dataclass(frozen=True)
class AxlesEkfTuning:
    """Noise intensities, the rolling test and what a valid speed promises (**assumed**)."""

    wheel_speed_noise_radps: float = field(default=0.05, metadata=bounds(gt=0))
    """An axle speed sensor's error (a count of 4096 pulses a turn over 10 ms: 0.044 rad/s
    RMS with its noise)."""
    torque_noise_nm: float = field(default=20.0, metadata=bounds(ge=0))
    """Each motor torque's noise: ``n_g / R`` times it in the creep force."""
    wheel_acceleration_walk: float = field(default=20.0, metadata=bounds(gt=0))
    """``sqrt(q_alpha)``, rad/s^2 per sqrt(s). With the speed sensor's error it sets the axle
    filters' bandwidth, ``(q_alpha / (z T_s))^(1/4)``: ~63 rad/s at 100 Hz. A slide
    protection's cut moves an axle's acceleration by tens of rad/s^2 within its period, and
    the published axle speeds are what a slide protection on the gateway's frames acts on: at
    ~37 rad/s (7) they lagged a sliding wheel by ~8 ms, and the stops on them came out up to
    7.8 % longer than on the true speeds over the brake sweep (docs/model.md sec. 9.1)."""
    accelerometer_noise_mps2: float = field(default=0.02, metadata=bounds(gt=0))
    """The accelerometer's white noise (docs/model.md sec. 9.2)."""
    accelerometer_bias_std_mps2: float = field(default=0.025, metadata=bounds(gt=0))
    """The bias's prior: within +-0.05 m/s^2 as ``2 sigma``."""
    bias_walk: float = field(default=5e-4, metadata=bounds(ge=0))
    """The bias's random walk, m/s^2 per sqrt(s): it drifts slowly."""
    grade_std_mps2: float = field(default=0.1, metadata=bounds(gt=0))
    """The grade's pull's prior: a grade within +-20 per mille as ``2 sigma``."""
    grade_walk: float = field(default=0.04, metadata=bounds(ge=0))
    """``g_s``'s random walk, m/s^2 per sqrt(s): a grade changing by up to 40 per mille over
    50-400 m (a vertical curve), 0.01-0.05 m/s^2 a second at 40-80 km/h. A random walk
    follows such a ramp some seconds behind: at 0.02 the estimate stood 0.04 m/s^2 off, twice
    its sigma, for a whole stop while the axles slid in turn, and the speed dead-reckoned on it
    held within its 2 sigma 0.88 of the time."""
    speed_walk_mps: float = field(default=0.01, metadata=bounds(gt=0))
    """The speed's own random walk, m/s per sqrt(s) (what the model leaves out)."""
    mass_walk_per_s: float = field(default=1e-4, metadata=bounds(ge=0))
    """``theta``'s random walk per sqrt(s): a train's mass changes only at stops."""
    creep_velocity_mps: float = field(default=0.01, metadata=bounds(gt=0))
    """``sigma_slip`` of a rolling axle, the part that does not grow with speed ..."""
    creep_share: float = field(default=0.002, metadata=bounds(ge=0, le=0.05))
    """... and the part that does: creep in adhesion is 0.1-0.3 % of the speed."""
    creep_memory_s: float = field(default=0.3, metadata=bounds(gt=0, le=10.0))
    """How long a rolling axle's creep keeps its value (it follows the force)."""
    force_memory_s: float = field(default=0.5, metadata=bounds(gt=0, le=10.0))
    """How long the creep forces' error keeps its value (the axle filters' lag behind a
    slipping wheel): the accelerometer teaches the mass and bias over such stretches."""
    acceleration_slack_mps2: float = field(default=0.3, metadata=bounds(gt=0))
    """What the rolling test allows beyond its 3 sigma (the creep's own changes)."""
    rolling_s: float = field(default=0.3, metadata=bounds(gt=0, le=10.0))
    """How long an axle must have passed the acceleration test to be taken as rolling."""
    gate_false_alarm: float = field(default=1e-3, metadata=bounds(gt=0, lt=0.5))
    """The chi-square gate's false-alarm rate on a rolling axle's innovation."""
    radar_noise_share: float = field(default=0.005, metadata=bounds(ge=0, le=0.5))
    """A Doppler radar's noise as a share of the speed (docs/model.md sec. 9.2) ..."""
    radar_noise_floor_mps: float = field(default=0.02, metadata=bounds(gt=0))
    """... and near standstill."""
    max_speed_std_rel: float = field(default=0.0033, metadata=bounds(gt=0, le=0.1))
    """The vehicle speed is valid while ``sigma`` is at most this share of it (``3 sigma``
    within the 1 % a wheel slide protection's reference needs) ..."""
    speed_std_floor_mps: float = field(default=0.03, metadata=bounds(gt=0))
    """... or at most this near standstill."""
    max_bias_std_mps2: float = field(default=0.01, metadata=bounds(gt=0))
    """The accelerometer's bias is valid while ``sigma`` is at most this."""
    max_mass_std_rel: float = field(default=0.025, metadata=bounds(gt=0, le=0.5))
    """The mass is valid while ``sigma`` is at most this share of it (a fifth of its prior's,
    ``mass_std_rel``)."""


@dataclass
class _AxleFilters:
    """The four ``[omega_k, alpha_k]`` Kalman filters, as arrays ``(4, 2)`` and ``(4, 2, 2)``."""

    x: FloatArray
    p: FloatArray


class AxlesEkf(Observer):
    """The vehicle speed and each axle's slip on plant D, from its axles and accelerometer."""

    name = "axles-ekf"
    input_names = (*TORQUE_NAMES, ACCELEROMETER_CHANNEL)
    optional_input_names = (ACCELEROMETER_CHANNEL,)
    measurement_names = (*SPEED_NAMES, RADAR_CHANNEL)
    optional_measurement_names = (RADAR_CHANNEL,)
    estimate_names = with_adhesion(
        (
            "vehicle_speed_mps",
            "reference_speed_mps",
            "mass_kg",
            "accelerometer_bias_mps2",
            *SPEED_NAMES,
            *(f"slip_velocity_{c}_mps" for c in CONTACTS),
            *(f"creep_force_{c}_n" for c in CONTACTS),
            *(f"mu_{c}" for c in CONTACTS),
        )
    )
    snapshot_attributes = (
        "_axles",
        "_forces_n",
        "_xv",
        "_pv",
        "_rolling_s",
        "_moved_mps",
        "_taken",
        "_mu",
        "_mu_std",
        "_lag.state",
    )

    def __init__(
        self,
        settings: ObserverSettings,
        plant: FourAxleParams,
        tuning: AxlesEkfTuning,
        initial_speed_mps: float,
        initial_mu0: float,
    ) -> None:
        super().__init__(settings)
        self._tuning = tuning
        self._params = plant
        self._radius = plant.wheel_radius_m
        self._inertia = plant.wheel_inertia_kgm2()
        self._gear = plant.gear_ratio
        self._mass = plant.mass_kg
        self._resistance = plant.resistance()
        self._load_shift = plant.load_shift()
        self.wheel_load_n = plant.static_axle_load_n()
        self._q_alpha = tuning.wheel_acceleration_walk**2
        self._z_omega = tuning.wheel_speed_noise_radps**2
        self._filter_lag_s = (self._z_omega * SENSOR_PERIOD_S / self._q_alpha) ** 0.25
        """How far the axle filters' accelerations lag a changing one: one over their
        bandwidth ``(q_alpha / (z T_s))^(1/4)``, ~16 ms."""
        self._gate = float(chi2.ppf(1.0 - tuning.gate_false_alarm, df=1))
        omega = initial_speed_mps / self._radius
        self._torques_nm = np.zeros(AXLES)
        self._lag = TorqueStepLag(np.zeros(AXLES))
        self._set_axles(
            _AxleFilters(
                np.column_stack((np.full(AXLES, omega), np.zeros(AXLES))),
                np.tile(np.diag([self._z_omega, 1.0]), (AXLES, 1, 1)),
            )
        )
        theta_std = mass_ratio_std(settings.uncertainty.mass_std_rel)
        self._xv = np.array([initial_speed_mps, 1.0, 0.0, 0.0])
        self._pv = np.diag(
            [
                self._unknown_slip_variance(initial_speed_mps),
                theta_std**2,
                tuning.grade_std_mps2**2,
                tuning.accelerometer_bias_std_mps2**2,
            ]
        )
        self._acceleration_mps2 = math.nan
        self._rolling_s = np.zeros(AXLES)
        self._moved_mps = np.zeros(AXLES)
        """What each axle moved the speed by over its last ``rolling_s`` (decaying)."""
        self._taken = np.zeros(AXLES, dtype=bool)
        self._mu = np.full(AXLES, initial_mu0)
        self._mu_std = np.full(AXLES, settings.uncertainty.mu_prior_std)
        self._dt_s = settings.period_s
        floor, share = std_limits(self.estimate_names, settings.uncertainty, self.wheel_load_n)
        for i, name in enumerate(self.estimate_names):
            if name in ("vehicle_speed_mps", "reference_speed_mps") or name.startswith("slip_"):
                floor[i], share[i] = tuning.speed_std_floor_mps, tuning.max_speed_std_rel
            elif name == "mass_kg":
                floor[i], share[i] = 0.0, tuning.max_mass_std_rel
            elif name == "accelerometer_bias_mps2":
                floor[i], share[i] = tuning.max_bias_std_mps2, 0.0
        self._std_limits = (floor, share)

    def _unknown_slip_variance(self, speed_mps: float) -> float:
        """How far an axle's circumferential speed may be from the vehicle's when nothing
        says it rolls: 5 % of the speed (**assumed**), with the speed floor."""
        return (0.05 * abs(speed_mps) + self._tuning.speed_std_floor_mps) ** 2

    # -- the axles -----------------------------------------------------------------------

    def creep_forces_n(self) -> FloatArray:
        """``F_k = (n_g T_k - J alpha_k) / R``, as of the axle filters' last step."""
        return self._forces_n

    def _set_axles(self, axles: _AxleFilters) -> None:
        self._axles = axles
        self._forces_n = np.asarray(
            (self._gear * self._torques_nm - self._inertia * axles.x[:, 1]) / self._radius
        )

    def _predict(self, dt_s: float, inputs: FloatArray) -> None:
        self._dt_s = dt_s
        self._torques_nm = torques = np.asarray(inputs[:AXLES], dtype=float)
        self._lag.take_torque(dt_s, torques)
        self._acceleration_mps2 = float(inputs[AXLES])
        phi = np.array([[1.0, dt_s], [0.0, 1.0]])
        q = self._q_alpha * np.array([[dt_s**3 / 3.0, dt_s**2 / 2.0], [dt_s**2 / 2.0, dt_s]])
        x = self._axles.x
        self._set_axles(
            _AxleFilters(
                np.column_stack((x[:, 0] + dt_s * x[:, 1], x[:, 1])),
                phi @ self._axles.p @ phi.T + q,
            )
        )
        self._predict_vehicle(dt_s)

    def _net_force_n(self, speed_mps: float) -> float:
        """``sum F_k - F_R(v)``."""
        return float(self.creep_forces_n().sum()) - self._resistance.force_n(speed_mps)

    def _has_accelerometer(self) -> bool:
        return math.isfinite(self._acceleration_mps2)

    def vehicle_acceleration_mps2(self) -> float:
        """``dv/dt`` now: the accelerometer's reading less the bias and grade, or the model's."""
        v, theta, grade, bias = (float(s) for s in self._xv)
        if self._has_accelerometer():
            return self._acceleration_mps2 - bias - grade
        return theta * self._net_force_n(v) / self._mass - grade

    def _predict_vehicle(self, dt_s: float) -> None:
        """Euler on ``dv/dt`` (module docstring); ``theta``, ``g_s``, ``b`` random walks."""
        t = self._tuning
        v, theta, _, _ = (float(s) for s in self._xv)
        phi = np.eye(4)
        if self._has_accelerometer():
            phi[0, 2:] = -dt_s
            speed_noise = t.speed_walk_mps**2 * dt_s + (t.accelerometer_noise_mps2 * dt_s) ** 2
        else:
            u = self._net_force_n(v)
            phi[0, 0] -= dt_s * theta * self._resistance.slope_n_per_mps(v) / self._mass
            phi[0, 1] = dt_s * u / self._mass
            phi[0, 2] = -dt_s
            speed_noise = t.speed_walk_mps**2 * dt_s
        acceleration = self.vehicle_acceleration_mps2()
        self._xv = self._xv + np.array([dt_s * acceleration, 0.0, 0.0, 0.0])
        q = np.diag(
            [
                speed_noise,
                t.mass_walk_per_s**2 * dt_s,
                t.grade_walk**2 * dt_s,
                t.bias_walk**2 * dt_s,
            ]
        )
        self._pv = phi @ self._pv @ phi.T + q

    def _measured_rates(self) -> FloatArray:
        return np.append(self._axles.x[:, 1], self.vehicle_acceleration_mps2())

    # -- the update ----------------------------------------------------------------------

    def _correct(self, measurements: FloatArray, usable: np.ndarray) -> tuple[FloatArray, float]:
        new, gaps_s = self.new_samples()
        fresh = usable & new
        predicted = np.append(self._axles.x[:, 0], self._xv[0])
        innovation = np.where(usable, measurements - predicted, np.nan)
        s = np.append(self._axles.p[:, 0, 0] + self._z_omega, self._pv[0, 0])
        alpha_before = self._axles.x[:, 1].copy()
        self._correct_axles(innovation[:AXLES], fresh[:AXLES])
        self._lag.take_correction(self._dt_s, alpha_before, self._axles.x[:, 1])
        if self._has_accelerometer():
            self._correct_specific_force()
        if fresh[AXLES]:
            s[AXLES] += self._correct_radar(float(measurements[AXLES]))
        self._correct_vehicle(measurements[:AXLES], fresh[:AXLES], gaps_s[:AXLES])
        self._update_friction()
        nis = float(np.sum(innovation[fresh] ** 2 / s[fresh])) if fresh.any() else math.nan
        return innovation[usable], nis

    def _correct_radar(self, speed_mps: float) -> float:
        """The radar's ground speed, ``v + n``, gated as an axle's is; returns its noise."""
        t = self._tuning
        noise = (t.radar_noise_share * abs(speed_mps) + t.radar_noise_floor_mps) ** 2
        innovation = speed_mps - float(self._xv[0])
        if innovation**2 <= self._gate * (float(self._pv[0, 0]) + noise):
            self._update(np.array([1.0, 0.0, 0.0, 0.0]), innovation, noise)
        return noise

    def _correct_axles(self, innovation: FloatArray, fresh: np.ndarray) -> None:
        """Each axle filter's update with its new sample (Joseph form)."""
        x, p = self._axles.x.copy(), self._axles.p.copy()
        for k in np.flatnonzero(fresh):
            s = p[k, 0, 0] + self._z_omega
            gain = p[k, :, 0] / s
            x[k] = x[k] + gain * innovation[k]
            i_kh = np.eye(2) - np.outer(gain, [1.0, 0.0])
            p[k] = i_kh @ p[k] @ i_kh.T + self._z_omega * np.outer(gain, gain)
        self._set_axles(_AxleFilters(x, p))

    def _force_noise_variance_n2(self) -> FloatArray:
        """Each axle's creep force's variance from its torque's noise and its acceleration's
        ``P``."""
        torque_std_n = self._gear * self._tuning.torque_noise_nm / self._radius
        return np.asarray(
            torque_std_n**2 + (self._inertia / self._radius) ** 2 * self._axles.p[:, 1, 1]
        )

    def _force_std_n(self) -> FloatArray:
        """Each axle's creep force's ``sigma``: its noise, and what the axle filter's lag
        leaves out of ``F = (n_g T - J alpha) / R`` while a slide protection steps the torque:
        the latest step, ``n_g (T - T_fast) / R`` (it moves ``F`` at once, and ``alpha`` only
        as the filter follows), and the acceleration's change over the lag,
        ``J alpha_rate T_lag / R`` (mass-ekf's two terms). Without them, in the soap brake
        test, the force of an axle sliding behind the first went out valid ~6 kN off with a
        sigma of 1.3 kN (5.5 % of its valid ticks beyond 3 sigma), and the friction inverted
        from it on 15 %."""
        return np.sqrt(
            self._force_noise_variance_n2()
            + (self._gear * self._lag.torque_step_nm(self._torques_nm) / self._radius) ** 2
            + (self._inertia * self._lag.alpha_rate * self._filter_lag_s / self._radius) ** 2
        )

    def _force_variance_n2(self) -> float:
        """The variance of ``sum F_k`` the vehicle filter takes: each axle's noise only (the
        lag's terms widen the published sigmas, not the filter's weighting)."""
        return float(self._force_noise_variance_n2().sum())

    def _correct_specific_force(self) -> None:
        """``a_m = theta (sum F - F_R) / M_0 + b``: the mass and the bias."""
        v, theta, _, bias = (float(s) for s in self._xv)
        u = self._net_force_n(v)
        h = np.array([0.0, u / self._mass, 0.0, 1.0])
        # The creep forces' error is a bias lasting ~force_memory_s, not noise: each tick's
        # share of it (the accelerometer's own noise with it).
        noise = (
            self._tuning.accelerometer_noise_mps2**2
            + theta**2 * self._force_variance_n2() / self._mass**2
            + self.settings.uncertainty.resistance_std_mps2**2
        ) * (self._tuning.force_memory_s / self._dt_s)
        innovation = self._acceleration_mps2 - (theta * u / self._mass + bias)
        s = float(h @ self._pv @ h) + noise
        if innovation**2 <= self._gate * s:
            self._update(h, innovation, noise)

    def _creep_std_mps(self, speed_mps: float) -> float:
        t = self._tuning
        return t.creep_velocity_mps + t.creep_share * abs(speed_mps)

    def _speed_known(self) -> bool:
        v = float(self._xv[0])
        limit = max(self._tuning.speed_std_floor_mps, self._tuning.max_speed_std_rel * abs(v))
        return float(self._pv[0, 0]) <= limit * limit

    def _correct_vehicle(
        self, measurements: FloatArray, fresh: np.ndarray, gaps_s: FloatArray
    ) -> None:
        """The vehicle's speed from each axle that rolls (module docstring's four tests)."""
        t = self._tuning
        decay = 1.0 - running_mean_weight(self._dt_s, t.rolling_s)
        self._moved_mps = self._moved_mps * decay
        acceleration = self.vehicle_acceleration_mps2()
        acceleration_var = self._acceleration_variance()
        circumferential = self._radius * np.asarray(measurements, dtype=float)
        forces = self.creep_forces_n()
        direction = np.sign(forces) * math.copysign(1.0, float(self._xv[0]) or 1.0)
        steady = np.abs(self._radius * self._axles.x[:, 1] - acceleration) <= (
            GATE_SIGMA * np.sqrt(self._radius**2 * self._axles.p[:, 1, 1] + acceleration_var)
            + t.acceleration_slack_mps2
        )
        self._rolling_s = np.where(steady, self._rolling_s + self._dt_s, 0.0)
        creep = self._creep_std_mps(float(self._xv[0]))
        wheel_var = self._radius**2 * self._z_omega
        # The creep is a bias lasting ~creep_memory_s, not noise: each sample's share of it.
        gaps = np.where(np.isfinite(gaps_s), gaps_s, self._dt_s)
        noise = creep**2 * t.creep_memory_s / np.maximum(gaps, self._dt_s) + wheel_var
        innovation = circumferential - float(self._xv[0])
        ahead = direction * innovation
        candidates = (
            fresh
            & (self._rolling_s >= t.rolling_s)
            & (ahead <= GATE_SIGMA * math.sqrt(creep**2 + wheel_var))
            & (innovation**2 <= self._gate * (float(self._pv[0, 0]) + noise))
        )
        if candidates.any() and not self._speed_known():
            # A slid axle cannot tell a speed that has drifted towards it: only the axle
            # furthest behind in the force's direction may take the speed back.
            best = int(np.argmin(np.where(candidates, ahead, np.inf)))
            candidates = np.arange(AXLES) == best
        left = self._taken & fresh & ~candidates
        if left.any():  # what the axles now seen to slip moved the speed by, unseen
            widened = self._pv.copy()
            widened[0, 0] += float(np.sum(self._moved_mps[left] ** 2))
            self._pv = widened
            self._moved_mps = np.where(left, 0.0, self._moved_mps)
        self._taken = np.where(fresh, candidates, self._taken)
        h = np.array([1.0, 0.0, 0.0, 0.0])
        for k in np.flatnonzero(candidates):
            before = float(self._xv[0])
            self._update(h, float(circumferential[k]) - before, float(noise[k]))
            self._moved_mps[k] += float(self._xv[0]) - before

    def _acceleration_variance(self) -> float:
        """The variance of the vehicle's acceleration as :meth:`vehicle_acceleration_mps2`
        gives it."""
        t, p = self._tuning, self._pv
        if self._has_accelerometer():
            return t.accelerometer_noise_mps2**2 + float(p[2, 2] + p[3, 3] + 2.0 * p[2, 3])
        u = self._net_force_n(float(self._xv[0]))
        theta = float(self._xv[1])
        return (
            (u / self._mass) ** 2 * float(p[1, 1])
            + theta**2 * self._force_variance_n2() / self._mass**2
            + float(p[2, 2])
        )

    def _update(self, h: FloatArray, innovation: float, noise: float) -> None:
        """One scalar measurement of ``x_v`` (Joseph form)."""
        p_h = self._pv @ h
        gain = p_h / (float(h @ p_h) + noise)
        self._xv = self._xv + gain * innovation
        i_kh = np.eye(4) - np.outer(gain, h)
        self._pv = i_kh @ self._pv @ i_kh.T + noise * np.outer(gain, gain)

    # -- what is published ---------------------------------------------------------------

    def _normal_forces_n(self) -> FloatArray:
        """``F_z,k = M g / 4 + c_k sum F`` with the mass learnt."""
        theta = max(float(self._xv[1]), 0.1)
        return np.asarray(
            self.wheel_load_n / theta + self._load_shift * float(self.creep_forces_n().sum())
        )

    def _update_friction(self) -> None:
        """Each sliding axle's ``mu_0`` from the steady LuGre law (module docstring)."""
        slip_mps = self._radius * self._axles.x[:, 0] - float(self._xv[0])
        slip_std_mps = self._slip_std_mps()
        adhesion = self.creep_forces_n() / self._normal_forces_n()
        friction = self._params.friction
        sliding = (np.abs(slip_mps) > GATE_SIGMA * slip_std_mps) & (
            np.abs(slip_mps) > friction.regularisation_velocity_mps * 10.0
        )
        mu, mu_std = self._mu.copy(), self._mu_std.copy()
        force_std = self._force_std_n()
        loads = self._normal_forces_n()
        for k in np.flatnonzero(sliding):
            speed = abs(float(slip_mps[k]))
            decay = math.exp(
                -((speed / friction.stribeck_velocity_mps) ** friction.stribeck_exponent)
            )
            level = abs(float(adhesion[k])) - friction.sigma2_s_per_m * speed
            estimate = level
            for _ in range(FRICTION_ITERATIONS):
                ratio = full_scale_coefficients(max(estimate, 1e-3)).friction_ratio_A
                estimate = level / (ratio + (1.0 - ratio) * decay)
            ratio = full_scale_coefficients(max(estimate, 1e-3)).friction_ratio_A
            shape = ratio + (1.0 - ratio) * decay
            # d(mu)/d|v_r| through the Stribeck decay, and the force's noise over the load
            slope = (
                estimate * (1.0 - ratio) * decay * friction.stribeck_exponent
                * (speed / friction.stribeck_velocity_mps) ** friction.stribeck_exponent / speed
            ) / shape  # fmt: skip
            load_rel = self.settings.uncertainty.wheel_load_std_rel * estimate
            mu[k] = estimate
            mu_std[k] = math.sqrt(
                (slope * float(slip_std_mps[k])) ** 2
                + (float(force_std[k]) / float(loads[k]) / shape) ** 2
                + load_rel**2
            )
        grow = self._dt_s / self.settings.uncertainty.mu_memory_s
        prior = self.settings.uncertainty.mu_prior_std
        mu_std = np.where(
            sliding, mu_std, np.minimum(np.hypot(mu_std, prior * math.sqrt(grow)), prior)
        )
        self._mu, self._mu_std = mu, mu_std

    def _estimates(self) -> FloatArray:
        omega = self._axles.x[:, 0]
        v = float(self._xv[0])
        theta = max(float(self._xv[1]), 0.1)
        slip = self._radius * omega - v
        return np.concatenate(
            (
                [v, v, self._mass / theta, float(self._xv[3])],
                omega,
                slip,
                self.creep_forces_n(),
                self._mu,
            )
        )

    def _slip_std_mps(self) -> FloatArray:
        """Each axle's slip velocity's sigma: the vehicle speed's and its own speed's."""
        return np.hypot(
            math.sqrt(float(self._pv[0, 0])), self._radius * np.sqrt(self._axles.p[:, 0, 0])
        )

    def _std(self) -> FloatArray:
        """``sigma_v`` from ``P_v`` (the rolling axles' creep is in it, as their noise); each
        axle's speed from its filter and how far the filter runs behind a torque step's
        acceleration and a changing one over its lag, its slip from both, its force from its
        acceleration's and torque's noise and the filter's lag (:meth:`_force_std_n`), the
        mass from ``sigma_theta``, the bias from ``P_v``."""
        vehicle = math.sqrt(float(self._pv[0, 0]))
        lag_s = self._filter_lag_s
        step = self._gear / self._inertia * np.abs(self._lag.torque_step_nm(self._torques_nm))
        behind = np.hypot(step, np.abs(self._lag.alpha_rate) * lag_s) * lag_s
        omega = np.hypot(np.sqrt(self._axles.p[:, 0, 0]), behind)
        slip = np.hypot(self._slip_std_mps(), self._radius * behind)
        force = self._force_std_n()
        theta = max(float(self._xv[1]), 0.1)
        bias = math.sqrt(float(self._pv[3, 3])) if self._has_accelerometer() else math.inf
        mass = self._mass / theta**2 * math.sqrt(float(self._pv[1, 1]))
        return np.concatenate(([vehicle, vehicle, mass, bias], omega, slip, force, self._mu_std))

    def _start_from(self, measurements: FloatArray, usable: np.ndarray) -> None:
        """After a restart only the sensors' speeds are known: the vehicle is taken to move at
        the radar's speed, or else the fastest axle's circumferential speed (a restart while
        braking), as uncertain as an unknown slip makes it, until an axle is seen to roll."""
        axles = usable[:AXLES]
        if not usable.any():
            return
        x = self._axles.x.copy()
        x[axles, 0], x[axles, 1] = measurements[:AXLES][axles], 0.0
        self._set_axles(_AxleFilters(x, self._axles.p))
        if usable[AXLES]:
            speed = float(measurements[AXLES])
        else:
            speed = self._radius * float(np.max(measurements[:AXLES][axles]))
        pv = self._pv.copy()
        pv[0, :] = pv[:, 0] = 0.0
        pv[0, 0] = self._unknown_slip_variance(speed)
        self._xv = np.array([speed, *self._xv[1:]])
        self._pv = pv
        self._rolling_s = np.zeros(AXLES)


def build(
    settings: ObserverSettings,
    plant: Plant,
    tuning: AxlesEkfTuning,
    initial_speed_mps: float,
    initial_mu0: float,
) -> AxlesEkf:
    """The registry's constructor (see :mod:`railobs.observers`)."""
    if not isinstance(plant, FourAxlePlant):
        raise TypeError("axles-ekf observes the four-axle vehicle (plant D) only")
    return AxlesEkf(settings, plant.params, tuning, initial_speed_mps, initial_mu0)
