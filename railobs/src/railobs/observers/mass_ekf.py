"""``mass-ekf``: vehicle speed from wheel speed and motor torque, with the train's mass
learnt while the wheels roll and used while they slip.

Paper 3's ``robust-lmi`` follows its model with the mass it was synthesised for:
with a mass it is not told (a train's varies by +-25 % with its load) its speed
drifts. What a wheel and its motor can tell, whatever the mass:

- **The creep force**, from the wheel alone. A linear Kalman filter on
  ``x_w = [omega, alpha]``, the wheel's speed and acceleration, the acceleration a
  random walk (``E[nu^2] = q_alpha``), measuring ``omega``; the creep force per axle
  is what the torque leaves,

  .. math::

      F = (n_g T_m - J \\alpha) / R.

  A torque ramp moves ``F`` at once, and ``alpha`` only as far as the wheel
  answers; the integral of ``F`` is the torque's impulse less the wheel's own
  (``J Delta omega / R``): it does not drift.
- **The vehicle's acceleration**, ``dv/dt = theta (n_w F - F_R(v)) / M_0 + a_u``,
  with ``theta = M_0 / M`` (the nominal mass over the true one) and ``a_u``
  what the running resistance's model misses, both random walks of an EKF on
  ``x_v = [v, theta, a_u]`` whose variance grows while nothing corrects it:
  a stretch of slip makes the speed's ``sigma`` grow by ``sigma_theta |a|``
  per second, and the valid flag clear once it is beyond the limit.
- **Rolling**, when the wheel's circumferential speed is the vehicle's to within
  its creep: ``R omega = v + v_r``, ``v_r ~ N(0, sigma_slip^2)``, a pseudo-measurement
  of ``v`` (of ``v`` only: a creep is a bias over ``creep_memory_s``, not noise). It
  is taken only while the wheel has been seen to roll for ``rolling_s``: its
  circumferential speed keeping step with the vehicle's model,
  ``r = R omega - v_model`` (``v_model`` the model's acceleration integrated, never
  corrected) within ``3 sigma_r + r_slack`` of its own running mean over
  ``rolling_s / 2`` (a slip taking off moves ``r`` by its slip velocity in a fraction
  of a second; a rolling wheel's ``r`` drifts only as fast as the model's
  acceleration is off), and within ``3 sqrt(S)`` of the estimate, and not ahead of
  it (in the direction of the force) by more than the creep. The ticks a slip
  taking off got in before it was seen widen the speed's variance by what it moved.
  A slip growing by less than the model's drift over that window, ``|a| sigma_theta
  rolling_s / 2``, is not told from the train's acceleration: the published speed is
  no surer than that drift (with the mass not yet learnt, full traction at 2.9 m/s
  went out valid 3.9 % off, said to 0.037 m/s, against a drift of 0.045).
- **The mass, over windows of rolling**: ``Delta(R omega) = theta I + a_u W`` over
  ``W = mass_window_s``, ``I = int (n_w F - F_R) / M_0 dt``, taken once the wheel has
  kept rolling for ``rolling_s`` after the window (a slip taking off is seen
  before it can teach a wrong mass).
- **Rolling shown by a torque change**, once the estimate is no longer valid. A
  wheel held at a steady slip (by the drive's power limit, or a creep controller)
  accelerates with the train as a rolling one does: from its speed and torque
  alone the two look alike. They differ in how the wheel answers a change of
  torque made while it seems to roll: a rolling wheel carries the train with it
  (``R n_g dT / (J + n_w^-1 M R^2)``), a slipping one moves alone
  (``R n_g dT / J``, ~20 times more). So a speed that has been lost is taken again
  from the wheel only after the torque has moved, while the wheel seemed to roll,
  by ``excitation_share`` of the drive's maximum (``|T_fast - T_slow|``, running
  means over 0.02 s and ``rolling_s``, the slow one restarted when a stretch of
  rolling starts: a slipping wheel at the power limit moves its torque itself) and
  the wheel has kept rolling for ``rolling_s`` after it.

Where the wheel never rolls (paper 3's case 1 slips from the start) the mass is
never learnt and the speed is flagged not valid once its drift may exceed the
limit. A wheel held at a steady slip while its estimate is still valid is taken
as rolling if its slip is within the gate (3 sigma of a valid speed: up to 4.5 %);
one held without a change of torque is never taken again once lost. One axle's
speed cannot tell more: a second axle or an accelerometer could
(``docs/uncertainty.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from railobs.arrays import FloatArray
from railobs.config import bounds
from railobs.observers.adhesion import with_adhesion
from railobs.observers.base import Observer, ObserverSettings
from railobs.observers.radius import radius_correction_name
from railobs.observers.robust_lmi import RobustLmi
from railobs.observers.uncertainty import (
    Consistency,
    TorqueStepLag,
    mass_ratio_std,
    passed_noise,
    running_mean_weight,
    std_limits,
)
from railobs.plants.base import Plant
from railobs.plants.locomotive import LocomotiveParams, LocomotivePlant

GATE_SIGMA = 3.0
"""How many standard deviations a rolling wheel's speed and acceleration may be off."""
WHEEL_FILTER_LAG_S = 0.025
"""How far the wheel filter's acceleration lags a changing one (its ~40 rad/s bandwidth):
the creep force's ``sigma`` has ``J / R`` times its rate of change over this lag, the wheel
speed's a torque step's acceleration over it."""


@dataclass(frozen=True)
class MassEkfTuning:
    """Noise intensities and the rolling test (defaults from the physics, **assumed**)."""

    wheel_speed_noise_radps: float = field(default=0.05, metadata=bounds(gt=0))
    """The wheel encoder's error: a count of 4096 pulses a turn over 10 ms is 0.15 rad/s,
    0.044 rad/s RMS, with its noise (paper 3's sensors, ``sim/scenarios/paper3-*``)."""
    torque_noise_nm: float = field(default=20.0, metadata=bounds(ge=0))
    """The motor torque's noise (paper 3's sensors): ``n_g / R`` times it in the force."""
    wheel_acceleration_walk: float = field(default=7.0, metadata=bounds(gt=0))
    """``sqrt(q_alpha)``, rad/s^2 per sqrt(s). With the encoder's error it sets the wheel
    filter's bandwidth, ``(q_alpha / (z T_s))^(1/4)``: ~40 rad/s with a 100 Hz encoder, a
    slip taking off followed in ~0.05 s."""
    creep_velocity_mps: float = field(default=0.01, metadata=bounds(gt=0))
    """``sigma_slip`` of a rolling wheel, the part that does not grow with speed ..."""
    creep_share: float = field(default=0.002, metadata=bounds(ge=0, le=0.05))
    """... and the part that does: creep in adhesion is 0.1-0.3 % of the speed."""
    creep_memory_s: float = field(default=0.3, metadata=bounds(gt=0, le=10.0))
    """How long a rolling wheel's creep keeps its value (it follows the force)."""
    slip_slack_mps: float = field(default=0.03, metadata=bounds(gt=0))
    """``r_slack``: what the rolling test allows beyond its 3 sigma (the creep's changes)."""
    rolling_s: float = field(default=0.3, metadata=bounds(gt=0, le=10.0))
    """How long the wheel must have passed the acceleration test to be taken as rolling."""
    excitation_share: float = field(default=0.05, metadata=bounds(gt=0, le=1.0))
    """The torque change, as a share of the drive's maximum, that shows a wheel rolls."""
    mass_window_s: float = field(default=1.0, metadata=bounds(gt=0, le=60.0))
    """``W``: the stretch of rolling each lesson of the mass is taken over."""
    speed_walk_mps: float = field(default=0.01, metadata=bounds(gt=0))
    """The speed's own random walk, m/s per sqrt(s) (what the model leaves out)."""
    mass_walk_per_s: float = field(default=1e-4, metadata=bounds(ge=0))
    """``theta``'s random walk per sqrt(s): a train's mass changes only at stops."""
    resistance_memory_s: float = field(default=60.0, metadata=bounds(gt=0))
    """How long the resistance's unmodelled part ``a_u`` keeps its value."""


class MassEkf(Observer):
    """The vehicle-speed estimator on plant C that learns the train's mass."""

    name = "mass-ekf"
    input_names = RobustLmi.input_names
    measurement_names = RobustLmi.measurement_names
    estimate_names = with_adhesion(
        (*RobustLmi.estimate_names, "creep_force_axle_n", radius_correction_name("axle"))
    )
    """Paper 3's estimator's, and the creep force it estimates on the way."""
    snapshot_attributes = (
        "_xw",
        "_pw",
        "_xv",
        "_pv",
        "_rolling_s",
        "_since_excitation_s",
        "_lag.state",
        "_torque_slow_nm",
        "_model_speed_mps",
        "_relative_mean_mps",
        "_impulse_mps",
        "_window_start",
        "_window_end",
        "_consistency.state",
        "_passed_noise",
    )

    def __init__(
        self,
        settings: ObserverSettings,
        plant: LocomotiveParams,
        tuning: MassEkfTuning,
        initial_speed_mps: float,
    ) -> None:
        super().__init__(settings)
        self._tuning = tuning
        self._radius = plant.wheel_radius_m
        self._inertia = plant.wheel_inertia_kgm2()
        self._gear = plant.gear_ratio
        self._axles = plant.axles
        self._mass = plant.mass_kg
        self._resistance = plant.resistance()
        self.wheel_load_n = plant.axle_load_n()
        uncertainty = settings.uncertainty
        self._q_alpha = tuning.wheel_acceleration_walk**2
        self._z_omega = tuning.wheel_speed_noise_radps**2
        omega = initial_speed_mps / self._radius
        self._xw = np.array([omega, 0.0])
        self._pw = np.diag([self._z_omega, 1.0])
        self._xv = np.array([initial_speed_mps, 1.0, 0.0])
        self._pv = np.diag(
            [
                self._unknown_slip_variance(initial_speed_mps),
                mass_ratio_std(uncertainty.mass_std_rel) ** 2,
                uncertainty.resistance_std_mps2**2,
            ]
        )
        self._a_u_variance = uncertainty.resistance_std_mps2**2
        self._torque_nm = 0.0
        self._rolling_s = 0.0
        self._since_excitation_s = -math.inf  # no change of torque seen
        self._lag = TorqueStepLag(0.0)
        self._torque_slow_nm = math.nan
        self._model_speed_mps = initial_speed_mps
        self._relative_mean_mps = 0.0
        self._impulse_mps = 0.0
        self._window_start: tuple[float, float, float] | None = None
        self._window_end: tuple[float, float, float] | None = None
        self._excitation_nm = tuning.excitation_share * plant.drive.max_torque_nm
        self._consistency = Consistency(1, uncertainty)
        self._passed_noise = 0.0
        """The encoder's noise beyond ``Z`` the wheel speed passes on
        (:func:`~railobs.observers.uncertainty.passed_noise`)."""
        floor, share = std_limits(("vehicle_speed_mps",), uncertainty, self.wheel_load_n)
        self._speed_limit = float(floor[0]), float(share[0])
        self._dt_s = settings.period_s

    def _unknown_slip_variance(self, speed_mps: float) -> float:
        """How far a wheel's circumferential speed may be from the vehicle's when nothing
        says it rolls: 5 % of the speed (**assumed**), with the speed floor."""
        floor = self.settings.uncertainty.speed_std_floor_mps
        return (0.05 * abs(speed_mps) + floor) ** 2

    # -- the wheel: omega and the creep force --------------------------------------------

    def _creep_force_n(self) -> float:
        """``F = (n_g T - J alpha) / R``."""
        return (self._gear * self._torque_nm - self._inertia * float(self._xw[1])) / self._radius

    def _predict(self, dt_s: float, inputs: FloatArray) -> None:
        self._dt_s = dt_s
        self._torque_nm = torque = float(inputs[0])
        self._lag.take_torque(dt_s, torque)
        if math.isnan(self._torque_slow_nm):  # the first torque is no change
            self._torque_slow_nm = torque
        self._torque_slow_nm += running_mean_weight(dt_s, self._tuning.rolling_s) * (
            torque - self._torque_slow_nm
        )
        self._predict_wheel(dt_s)
        self._predict_vehicle(dt_s)

    def _predict_wheel(self, dt_s: float) -> None:
        """``x_w^- = Phi x_w``, ``P^- = Phi P Phi^T + Q`` (``Q`` exact for ``q_alpha``)."""
        phi = np.array([[1.0, dt_s], [0.0, 1.0]])
        omega, alpha = self._xw
        self._xw = np.array([omega + dt_s * alpha, alpha])
        q = self._q_alpha * np.array([[dt_s**3 / 3.0, dt_s**2 / 2.0], [dt_s**2 / 2.0, dt_s]])
        self._pw = phi @ self._pw @ phi.T + q

    def _measured_rates(self) -> FloatArray:
        return np.array([float(self._xw[1])])

    # -- the vehicle: speed, mass ratio and the resistance's error ------------------------

    def _net_force_n(self, speed_mps: float) -> float:
        """``n_w F - F_R(v)`` with the wheel filter's creep force."""
        return self._axles * self._creep_force_n() - self._resistance.force_n(speed_mps)

    def _predict_vehicle(self, dt_s: float) -> None:
        """Euler on ``dv/dt = theta u / M_0 + a_u``; ``theta`` a walk, ``a_u`` a first-order
        Gauss-Markov process with variance ``epsilon_0^2``."""
        t = self._tuning
        v, theta, a_u = (float(x) for x in self._xv)
        u = self._net_force_n(v)
        decay = math.exp(-dt_s / t.resistance_memory_s)
        phi = np.array(
            [
                [1.0 - dt_s * theta * self._resistance.slope_n_per_mps(v) / self._mass,
                 dt_s * u / self._mass, dt_s],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, decay],
            ]
        )  # fmt: skip
        acceleration = theta * u / self._mass + a_u
        self._model_speed_mps += dt_s * acceleration
        self._impulse_mps += dt_s * u / self._mass
        self._xv = np.array([v + dt_s * acceleration, theta, decay * a_u])
        q = np.diag(
            [
                t.speed_walk_mps**2 * dt_s,
                t.mass_walk_per_s**2 * dt_s,
                self._a_u_variance * (1.0 - decay * decay),
            ]
        )
        self._pv = phi @ self._pv @ phi.T + q

    # -- the update ----------------------------------------------------------------------

    def _correct(self, measurements: FloatArray, usable: np.ndarray) -> tuple[FloatArray, float]:
        innovation, s = self._correct_wheel(float(measurements[0]))
        new, gaps_s = self.new_samples()
        if new[0]:  # a held sample shows no more of the encoder's error than its first tick
            self._consistency.update(
                np.array([innovation]), np.array([s]), np.ones(1, dtype=bool), float(gaps_s[0])
            )
        lag = self.settings.measurement_lag_s * self._measured_rates()[0]
        self._passed_noise = float(
            passed_noise(
                np.array([s - self._z_omega]),
                np.array([self._z_omega]),
                np.array([lag * lag]),
                self._consistency.usual_mean_square,
            )[0]
        )
        self._correct_vehicle()
        return np.array([innovation]), innovation * innovation / s

    def _correct_wheel(self, omega_measured: float) -> tuple[float, float]:
        alpha_before = float(self._xw[1])
        innovation = omega_measured - float(self._xw[0])
        s = float(self._pw[0, 0]) + self._z_omega
        gain = self._pw[:, 0] / s
        self._xw = self._xw + gain * innovation
        i_kh = np.eye(2) - np.outer(gain, [1.0, 0.0])
        self._pw = i_kh @ self._pw @ i_kh.T + self._z_omega * np.outer(gain, gain)
        self._lag.take_correction(self._dt_s, alpha_before, float(self._xw[1]))
        return innovation, s

    def _slip_deviation_mps(self) -> tuple[float, float]:
        """``|r - r_bar|`` and its bound ``3 sigma_r + r_slack``, ``sigma_r`` from the
        wheel's speed and the lag of ``r_bar`` behind a drift that a mass off by
        ``sigma_theta`` makes."""
        t = self._tuning
        relative = self._radius * float(self._xw[0]) - self._model_speed_mps
        weight = running_mean_weight(self._dt_s, 0.5 * t.rolling_s)
        self._relative_mean_mps += weight * (relative - self._relative_mean_mps)
        drift = self._mass_drift_mps()
        wheel = self._wheel_speed_variance()
        bound = GATE_SIGMA * math.sqrt(wheel + drift * drift) + t.slip_slack_mps
        return abs(relative - self._relative_mean_mps), bound

    def _mass_drift_mps(self) -> float:
        """How far the model's speed may drift over the rolling test's window,
        ``|n_w F - F_R| / M_0 sigma_theta rolling_s / 2``: a slip growing by less is not told
        from the train's acceleration."""
        return (
            abs(self._net_force_n(float(self._xv[0]))) / self._mass
            * math.sqrt(float(self._pv[1, 1])) * 0.5 * self._tuning.rolling_s
        )  # fmt: skip

    def _wheel_speed_variance(self) -> float:
        """The circumferential speed's variance, ``R^2 P_omega c^2``, m^2/s^2."""
        return self._radius**2 * float(self._pw[0, 0]) * self._consistency.factor**2

    def _correct_vehicle(self) -> None:
        """Take ``R omega`` as the vehicle's speed while the wheel rolls, and learn the mass
        from what it gained over windows of rolling (module docstring)."""
        t = self._tuning
        deviation, bound = self._slip_deviation_mps()
        if deviation > bound:
            if self._rolling_s >= t.rolling_s:  # taken as rolling until this tick: the slip
                widened = self._pv.copy()  # the last ticks let in is not known
                widened[0, 0] += deviation * deviation
                self._pv = widened
            self._rolling_s, self._since_excitation_s = 0.0, -math.inf
            self._window_start = self._window_end = None
            # Only a change of torque while the wheel rolls shows it rolls: a slipping wheel
            # at the drive's power limit changes the torque by its own speed.
            self._torque_slow_nm = self._lag.torque_fast_nm
            return
        self._rolling_s += self._dt_s
        self._since_excitation_s += self._dt_s
        if abs(self._lag.torque_fast_nm - self._torque_slow_nm) >= self._excitation_nm:
            self._since_excitation_s = max(self._since_excitation_s, 0.0)
        shown = self._since_excitation_s >= t.rolling_s
        if self._rolling_s < t.rolling_s or not (shown or self._speed_known()):
            return
        self._learn_mass()
        circumferential = self._radius * float(self._xw[0])
        creep = self._creep_std_mps(circumferential)
        wheel = self._wheel_speed_variance()
        # The creep is a bias lasting ~creep_memory_s, not noise: each tick's share of it.
        noise = creep**2 * t.creep_memory_s / self._dt_s + wheel
        innovation = circumferential - float(self._xv[0])
        s = float(self._pv[0, 0]) + noise
        # A slipping wheel is ahead of the vehicle in the direction of its force: faster in
        # traction, slower in braking. Beyond the creep, that is a slip, not a correction.
        ahead = math.copysign(innovation, self._creep_force_n() * float(self._xv[0]))
        slipping = ahead > GATE_SIGMA * math.sqrt(creep**2 + wheel)
        if not shown and (slipping or innovation**2 > GATE_SIGMA**2 * s):
            return
        # The speed only: what each tick's wheel says of the mass is taken over windows.
        self._update(np.array([1.0, 0.0, 0.0]), innovation, noise, np.array([1.0, 0.0, 0.0]))

    def _learn_mass(self) -> None:
        """``Delta(R omega) = theta I + a_u W`` over a window ``W`` of rolling, with
        ``I = int (n_w F - F_R) / M_0 dt``, taken once the wheel has kept rolling for
        ``rolling_s`` after it: a slip taking off is seen before it can teach a wrong mass."""
        t, now = self._tuning, self._last_time_s or 0.0
        point = (now, self._radius * float(self._xw[0]), self._impulse_mps)
        if self._window_start is None:
            self._window_start = point
            return
        if self._window_end is None:
            if now - self._window_start[0] >= t.mass_window_s:
                self._window_end = point
            return
        if now - self._window_end[0] < t.rolling_s:
            return
        (t0, r0, i0), (t1, r1, i1) = self._window_start, self._window_end
        impulse, length = i1 - i0, t1 - t0
        gained = r1 - r0
        noise = (t.creep_velocity_mps + t.creep_share * abs(gained)) ** 2
        noise += 2.0 * self._wheel_speed_variance()
        h = np.array([0.0, impulse, length])
        innovation = gained - float(h @ self._xv)
        if innovation**2 <= GATE_SIGMA**2 * (float(h @ self._pv @ h) + noise):
            self._update(h, innovation, noise, np.ones(3))
        self._window_start, self._window_end = self._window_end, None

    def _update(self, h: FloatArray, innovation: float, noise: float, taken: FloatArray) -> None:
        """One scalar measurement of ``x_v``; ``taken`` masks the states it may move (the
        Joseph form keeps ``P`` right for a gain so restricted)."""
        p_h = self._pv @ h
        gain = taken * p_h / (float(h @ p_h) + noise)
        self._xv = self._xv + gain * innovation
        i_kh = np.eye(3) - np.outer(gain, h)
        self._pv = i_kh @ self._pv @ i_kh.T + noise * np.outer(gain, gain)

    def _creep_std_mps(self, circumferential_mps: float) -> float:
        """``sigma_slip`` of a rolling wheel at a circumferential speed."""
        t = self._tuning
        return t.creep_velocity_mps + t.creep_share * abs(circumferential_mps)

    def _speed_known(self) -> bool:
        """The vehicle speed's ``sigma`` within a valid one's limit (:func:`std_limits`)."""
        floor, share = self._speed_limit
        bound = max(floor, share * abs(float(self._xv[0])))
        return float(self._pv[0, 0]) <= bound * bound

    # -- what is published ---------------------------------------------------------------

    def _estimates(self) -> FloatArray:
        omega, v = float(self._xw[0]), float(self._xv[0])
        return np.array([omega, self._radius * omega - v, v, v, self._creep_force_n(), 0.0])

    def _settled(self) -> bool:
        return self._consistency.settled

    def _normal_forces_n(self) -> FloatArray:
        """The axle's load is the train's weight over its axles: the model's over ``theta``,
        the mass as learnt (``M = M_0 / theta``). Taken as the model's with an untold load's
        ``epsilon_Fz``, a train 25 % lighter had its utilised adhesion covered on 84 % of
        the run."""
        return np.array([self.wheel_load_n / self._theta()])

    def _normal_force_std_rel(self) -> FloatArray:
        """... as sure as the mass: ``sigma_theta / theta``."""
        return np.array([math.sqrt(float(self._pv[1, 1])) / self._theta()])

    def _theta(self) -> float:
        """``theta = M_0 / M``, kept within ``[0.5, 2]`` for a load (**assumed**: a train
        that is not half or twice the model's)."""
        return min(max(float(self._xv[1]), 0.5), 2.0)

    def _std(self) -> FloatArray:
        """``sigma_omega`` and ``sigma_alpha`` from ``P_w`` scaled by the consistency, with
        the output error that is not noise, the encoder's noise beyond ``Z`` the estimate
        passes on (:func:`~railobs.observers.uncertainty.passed_noise`), what the
        measurement lag hides,
        ``T_lag domega/dt``, and the filter's own lag behind a changing acceleration and
        behind a torque step (:meth:`_torque_step_lag_radps`);
        ``sigma_F`` from ``sigma_alpha``, the torque's noise and its latest step;
        ``sigma_v`` from ``P_v``,
        the creep and the model's drift over the rolling test's window; the slip's adds
        both. With no reference speed the wheel's radius is never learnt: it is the
        model's, to ``sigma_prior`` (``wheel_radius_std_rel``, published as the radius
        correction, never valid), and the vehicle's speed from the wheel's turning, like
        the force from its torque, is that much less sure."""
        factor = self._consistency.factor
        excess = float(self._consistency.excess[0])
        lag = self.settings.measurement_lag_s * self._measured_rates()[0]
        step = self._torque_step_lag_radps()
        omega = math.sqrt(
            float(self._pw[0, 0]) * factor**2 + excess**2 + lag**2 + self._passed_noise + step**2
        )
        alpha = math.hypot(
            math.sqrt(float(self._pw[1, 1])) * factor, self._lag.alpha_rate * WHEEL_FILTER_LAG_S
        )
        # A torque step moves F at once, and the wheel's acceleration only as the filter
        # follows: until then the step itself, T - T_fast, is what F may be off by.
        torque = math.hypot(self._tuning.torque_noise_nm, self._lag.torque_step_nm(self._torque_nm))
        force = math.hypot(self._inertia / self._radius * alpha, self._gear * torque / self._radius)
        radius_std = self.settings.uncertainty.wheel_radius_std_rel
        force = math.hypot(force, radius_std * self._creep_force_n())
        vehicle = math.hypot(
            math.sqrt(float(self._pv[0, 0])),
            self._creep_std_mps(self._radius * float(self._xw[0])),
            self._mass_drift_mps(),
            radius_std * float(self._xv[0]),
        )
        slip = math.hypot(vehicle, self._radius * omega)
        return np.array([omega, slip, vehicle, vehicle, force, radius_std])

    def _torque_step_lag_radps(self) -> float:
        """How far the wheel's speed may be off after a torque step, ``(n_g / J) |T - T_fast|
        T_lag``: a step moves the acceleration of a sliding wheel, whose creep force does not
        answer it, by ``n_g dT / J`` at once, and the filter's random-walk acceleration takes
        that on only over its lag, :data:`WHEEL_FILTER_LAG_S`. On a rolling wheel the train
        takes the step and the term only widens ``sigma`` for ~``T_fast``. Without it, braking
        on a slippery rail under a slide protection's cuts with an encoder five times noisier
        than ``Z``, 2.8 % of the valid wheel speeds lay beyond 3 sigma."""
        torque_step_nm = abs(self._lag.torque_step_nm(self._torque_nm))
        return self._gear / self._inertia * torque_step_nm * WHEEL_FILTER_LAG_S

    def _start_from(self, measurements: FloatArray, usable: np.ndarray) -> None:
        """After a restart only the wheel speed is known: the vehicle is taken to move at
        its circumferential speed, as uncertain as an unknown slip makes it, until the
        wheel is seen to roll."""
        if usable[0]:
            omega = float(measurements[0])
            speed = self._radius * omega
            self._xw = np.array([omega, 0.0])
            self._xv = np.array([speed, *self._xv[1:]])
            pv = self._pv.copy()
            pv[0, :] = pv[:, 0] = 0.0
            pv[0, 0] = self._unknown_slip_variance(speed)
            self._pv = pv


def build(
    settings: ObserverSettings,
    plant: Plant,
    tuning: MassEkfTuning,
    initial_speed_mps: float,
    initial_mu0: float,
) -> MassEkf:
    """The registry's constructor (see :mod:`railobs.observers`)."""
    del initial_mu0  # the friction is not modelled: the creep force is estimated directly
    if not isinstance(plant, LocomotivePlant):
        raise TypeError("mass-ekf observes the locomotive (plant C) only")
    return MassEkf(settings, plant.params, tuning, initial_speed_mps)
