"""``ekf-mu``: one EKF on the running gear's five speeds and the four friction coefficients.

Paper 1's ``ekf-pe`` holds the friction out of its filter: a parameter
estimator moves it on the output error, with a return to the belief. Off the
paper's cases that is what it estimates whenever the wheels do not hold it off.
Here the friction coefficients are states of the filter, each a
random walk:

.. math::

    x = [\\omega_{ij}, \\omega_R, \\mu_{ij}], \\qquad
    \\dot\\omega_{ij} = (T_{ij} - r_W F_x(w_{ij}, v, \\mu_{ij})) / J_W, \\quad
    \\dot\\omega_R = r_R \\textstyle\\sum F_{x,ij} / J_R, \\quad
    \\dot\\mu_{ij} = \\nu_{ij}, \\; E[\\nu^2] = q_{seen} + (q_\\mu - q_{seen})(1 - s_{ij}),
    \\quad s_{ij} = \\min(\\mu_{ij} |\\partial F_{x,ij} / \\partial\\mu_{ij}| / |F_{x,ij}|, 1)

so the measurement update moves each friction coefficient exactly as far as
its wheel's and the roller's innovations say, weighted by how much the force
depends on it (``dFx/dmu0`` in the Jacobian), above a roller speed where the
slip ratio means something (``friction_min_speed_mps``): while a wheel coasts that
partial vanishes, the friction holds its last observed value and its variance
grows by ``q_mu`` per second, and the published ``sigma_mu`` says it is not
observable now. Where the friction sets the whole force (``s = 1``: the contact
uses all of it) the random walk is ``q_seen``, a hundred times slower: a friction
followed at ``q_mu`` takes the encoders' noise into the wheels' modelled speeds
(over the sweep, 0.76 % of speed RMS at worst against 0.55 %). ``s`` is the force's
elasticity in the friction: 0 in the creep law's linear part, where the force does
not depend on it. Taken as ``|dFx/dmu0| / F_z`` instead, a saturated wheel on
Polach's slowly rising ``arctan`` branch counted 2.6 % unseen, and that share of
``q_mu`` was 1.3 times the ``q_seen`` of then, 2e-4 (worst speed RMS 0.542 %; 0.514 % with
this ``s``, 0.494 % with ``q_seen`` halved too). No belief is
returned to; the initial belief is only the start, with variance ``sigma_prior^2``.

``Z`` is what the encoders' noise is, learnt from their own samples
(:class:`~railobs.observers.uncertainty.SensorNoise`), at least ``measurement_noise``:
a filter told 0.2 rad/s of an encoder giving 0.6 followed that noise into its
frictions. A wheel whose innovations stand off 0 over ``T_lost`` is taken again
from its encoder (:meth:`EkfMu._correct`). The friction published is the one at the
load the wheel module's load cell measures, where the rig has them
(:meth:`EkfMu._publish_for_loads`): an untold load of 0.86 of the nominal one made a
friction of 0.23 read as 0.2; without them no friction above ~0.11 is known to 0.02.

Prediction is the linearly implicit Euler step with the analytic Jacobian
(as in ``ekf-pe``), ``Phi = (I - hJ)^-1``, ``x^- = x + h Phi f``,
``P^- = Phi (P + Q h) Phi^T``; the update is the Joseph form over the
measurements at hand. The noise defaults are the rig's sensors', not a fit:
the wheel encoders' 0.2 rad/s and the roller's 0.01 rad/s with their 0.01 rad/s
resolution (``measurement_noise``), and the half-window lag of each
measurement: each measurement is brought forward to now along the model's rate over its
age and that lag (:meth:`EkfMu._measured_rates`), and the lag's variance,
``(T_lag domega/dt)^2``, is still added to ``S``, the rate being the model's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

from railobs.arrays import FloatArray
from railobs.config import bounds
from railobs.contact.polach_kernel import contact_point
from railobs.observers import ekf_mu_kernel as kernel
from railobs.observers.adhesion import with_adhesion
from railobs.observers.base import Observer, ObserverSettings
from railobs.observers.ekf_mu_kernel import SPEEDS, STATES
from railobs.observers.ekf_pe import ESTIMATE_NAMES
from railobs.observers.radius import RadiusCalibration, WheelRadii, radius_correction_name
from railobs.observers.uncertainty import (
    Consistency,
    SensorNoise,
    passed_noise,
    running_mean_weight,
)
from railobs.plants.base import Plant
from railobs.plants.running_gear import (
    INPUT_NAMES,
    STATE_NAMES,
    WHEELS,
    RunningGearParams,
    RunningGearPlant,
)
from railobs.plants.running_gear_kernel import rates_and_jacobian


@dataclass(frozen=True)
class EkfMuTuning:
    """The joint filter's noise intensities (defaults: the rig's sensors, **assumed**)."""

    process_noise: tuple[float, ...] = (0.1, 0.1, 0.1, 0.1, 0.001)
    """The speeds' ``Q`` diagonal, (rad/s)^2 per second: the model's torque and inertia errors."""
    measurement_noise: tuple[float, ...] = (0.04, 0.04, 0.04, 0.04, 2e-4)
    """``Z`` diagonal, (rad/s)^2: the least the encoders' noise and resolution may be; the
    filter learns what they are (:class:`~railobs.observers.uncertainty.SensorNoise`)."""
    friction_noise_per_s: float = field(default=0.01, metadata=bounds(gt=0))
    """``q_mu``, 1/s: how fast the track's friction may move unseen (0.1 in one second) ..."""
    seen_friction_noise_per_s: float = field(default=1e-4, metadata=bounds(gt=0))
    """... and while it sets the contact's whole force (0.01 in a second: a ramp of 0.15 over a
    run is 0.008 a second; a sudden drop is the lost wheels' rule's)."""
    lost_wheel_time_s: float = field(default=0.02, metadata=bounds(gt=0))
    """``T_lost``: over how long a wheel's innovations must stand off 0 ..."""
    lost_wheel_sigmas: float = field(default=5.0, metadata=bounds(gt=0))
    """... by more than this many of their noise-only deviations for the filter to take the
    wheel again from its encoder (on noise alone: once in ~10^6 windows)."""
    grip_sigmas: float = field(default=3.0, metadata=bounds(gt=0))
    """A wheel at its friction's limit whose innovations over ``T_lost`` stand off towards a
    smaller slip than the limit lets it by more than this many deviations grips beyond it:
    its friction is not observable now (one-sided, on noise alone 0.13 % of windows;
    **assumed**). See :meth:`EkfMu._std`."""
    change_time_s: float = field(default=0.1, metadata=bounds(gt=0))
    """``T_change``: the change test's longer window (**assumed**): a friction that moves under
    a wheel at its limit faster than ``q_seen`` lets the filter follow leaves the wheel's
    innovations off 0 by 1.5-3 of their deviations over ``T_lost``, for hundreds of
    milliseconds, short of the lost wheels' rule; an offset that lasts stands out
    ``sqrt(T_change / T_lost)``, 2.2 times, more over ``T_change``."""
    friction_rate_time_s: float = field(default=0.25, metadata=bounds(gt=0))
    """``T_rate``: over how long a friction's rate is taken for how far it may lag
    (**assumed**; see :meth:`EkfMu._friction_lag`)."""
    change_false_alarm: float = field(default=1e-3, metadata=bounds(gt=0, lt=1))
    """The change test's false-alarm probability per window (**assumed**): an alarm holds the
    friction, and its force at the limit, not known for ``T_change`` ..."""
    sudden_change_false_alarm: float = field(default=1e-4, metadata=bounds(gt=0, lt=1))
    """... and over ``T_lost`` raises the friction's variance too only at this one (**assumed**:
    each raise lets the encoders' noise into the friction and the speeds; at 1e-3 the design
    sweep's worst speed RMS went 0.497 -> 0.508 %). See :meth:`EkfMu._detect_changes`."""
    initial_speed_variance: float = field(default=0.1, metadata=bounds(gt=0))
    initial_friction_std: float = field(default=0.1, metadata=bounds(gt=0))
    """``sigma_prior``: how far the belief may be off (**assumed**: +-0.1)."""
    mu_min: float = field(default=0.02, metadata=bounds(gt=0))
    mu_max: float = field(default=1.0, metadata=bounds(gt=0))
    friction_min_speed_mps: float = field(default=0.05, metadata=bounds(ge=0))
    """Below this roller speed the measurements do not move the frictions: about twice the
    slip velocity the wheel encoders' noise makes (0.2 rad/s on a 0.1 m wheel: 0.02 m/s).
    There the slip ratio ``w / v`` is that noise over a vanishing ``v``, which the creep law
    reads as a saturated contact: at standstill it made a friction of 0.02-0.06 under a
    true 0.18 look observed."""


LOAD_NAMES = tuple(f"normal_force_{wheel}_n" for wheel in WHEELS)
"""The wheel modules' load cells, where the rig has them."""


class EkfMu(Observer):
    """The joint EKF on plant A: speeds and friction coefficients."""

    name = "ekf-mu"
    input_names = (*INPUT_NAMES, *LOAD_NAMES)
    optional_input_names = LOAD_NAMES
    measurement_names = STATE_NAMES
    estimate_names = with_adhesion(
        (*ESTIMATE_NAMES, *(radius_correction_name(wheel) for wheel in WHEELS))
    )
    snapshot_attributes = (
        *("x", "p", "_contacts", "_rates", "_consistency.state", "_passed_noise"),
        *("_sensor_noise.state", "_lost", "_load_ratio", "_load_std_rel", "_mean_mu", "_recent_mu"),
        *("_radius.state", "_torques_nm", "_change_windows", "_since_change_s"),
        "_since_update_s",
    )

    def __init__(
        self,
        settings: ObserverSettings,
        plant: RunningGearParams,
        tuning: EkfMuTuning,
        initial_speed_mps: float,
        initial_mu0: float,
    ) -> None:
        super().__init__(settings)
        if len(tuning.process_noise) != SPEEDS or len(tuning.measurement_noise) != SPEEDS:
            raise ValueError("ekf-mu: process_noise and measurement_noise need 5 values each")
        self.plant = plant
        self.tuning = tuning
        self.wheel_load_n = plant.normal_force_n
        self._constants = plant.kernel_constants
        self._speed_noise = np.array(tuning.process_noise, dtype=float)
        self._friction_noise = (tuning.seen_friction_noise_per_s, tuning.friction_noise_per_s)
        self._sensor_noise = SensorNoise(
            np.array(tuning.measurement_noise), settings.uncertainty.usual_innovation_time_s
        )
        self._z = self._sensor_noise.variance
        self._lost = (np.zeros(4), np.zeros(4))
        self._change_windows = np.zeros((2, 2, SPEEDS))
        """The change test's running means over ``T_lost`` and ``T_change`` (per window, the
        rows of :func:`~railobs.observers.ekf_mu_kernel.detect_changes`'s ``window``)."""
        self._since_change_s = np.full(4, math.inf)
        held = float(chi2.isf(tuning.change_false_alarm, 1))
        reset = float(chi2.isf(tuning.sudden_change_false_alarm, 1))
        self._change_thresholds = ((held, reset), (held, held))
        """Per window (``T_lost``, ``T_change``), the chi-square bounds beyond which a change
        is held and beyond which the friction's variance is raised too."""
        self._mean_mu = np.full(4, initial_mu0)
        """Each friction's running mean over ``T_mu``: how far it has moved lately ..."""
        self._recent_mu = np.full(4, initial_mu0)
        """... and over ``T_rate``: how fast it moves now (:meth:`_friction_lag`)."""
        wheel = initial_speed_mps / plant.wheel_radius_m
        self.x = np.array(
            [wheel] * 4 + [initial_speed_mps / plant.roller_radius_m] + [initial_mu0] * 4
        )
        self.p = np.diag(
            [tuning.initial_speed_variance] * SPEEDS + [tuning.initial_friction_std**2] * 4
        )
        self._contacts = self._contacts_at(self.x)
        self._rates = np.zeros(SPEEDS)
        self._consistency = Consistency(SPEEDS, settings.uncertainty)
        self._passed_noise = np.zeros(SPEEDS)
        """The sensor noise beyond ``Z`` each speed's estimate passes on
        (:func:`~railobs.observers.uncertainty.passed_noise`)."""
        self._dt_s = settings.period_s
        self._since_update_s = 0.0
        """The time since the filter's last update with a new sample."""
        self._mu_bounds = (tuning.mu_min, tuning.mu_max)
        self._radii = (plant.wheel_radius_m, plant.roller_radius_m)
        self._load_ratio = np.ones(4)
        self._load_std_rel = np.full(4, settings.uncertainty.wheel_load_std_rel)
        self._load_stds = (
            settings.uncertainty.measured_load_std_rel,
            settings.uncertainty.wheel_load_std_rel,
        )
        self._weights_dt_s = math.nan
        self._weights_at_dt = (0.0, 0.0, 0.0, 0.0)
        self._radii_learnt = WheelRadii(
            (0, 1, 2, 3),
            plant.wheel_radius_m,
            settings.radius,
            settings.uncertainty.wheel_radius_std_rel,
        )
        self._radius = self._radii_learnt.calibration
        self._all_speeds = np.arange(SPEEDS)
        self._saturated_n = np.full(4, tuning.mu_min * plant.normal_force_n)
        """Each contact's least saturated force, ``mu_min F_z`` (:mod:`.radius`)."""
        self._torques_nm = np.zeros(4)

    @property
    def learnt_radii(self) -> tuple[tuple[str, ...], RadiusCalibration]:
        return WHEELS, self._radius

    def restart(self) -> None:
        """As every observer's, but the wheels' radii learnt so far are kept: a wheel does
        not change when its filter starts again."""
        kept = self._radius.state
        super().restart()
        self._radius.state = kept

    def _contacts_at(self, x: FloatArray) -> FloatArray:
        return rates_and_jacobian(x[:SPEEDS], np.zeros(4), x[SPEEDS:], self._constants)[2]

    def _predict(self, dt_s: float, inputs: FloatArray) -> None:
        """Compiled: :func:`~railobs.observers.ekf_mu_kernel.predict`."""
        self._publish_for_loads(inputs[4:])
        self._torques_nm = inputs[:4]
        self.x, self.p, self._rates, self._contacts = kernel.predict(
            self.x,
            self.p,
            inputs[:4],
            self._constants,
            self._speed_noise,
            self._friction_noise,
            dt_s,
            self._mu_bounds,
        )
        self._dt_s = dt_s

    def _correct(self, measurements: FloatArray, usable: np.ndarray) -> tuple[FloatArray, float]:
        """The update (compiled: :func:`~railobs.observers.ekf_mu_kernel.update`) with ``Z`` the
        encoders' noise as learnt from their samples, then the lost wheels' rule
        (:func:`~railobs.observers.ekf_mu_kernel.reacquire`): a wheel whose innovations stand
        off 0 over ``T_lost`` is taken again from its encoder, its friction's variance back to
        at least the belief's. Where the model has the wheel rolling at a friction it does
        not have (a start at a belief above the track's), the contact's stiffness holds the
        wheel's covariance to nothing and with it the gain: the wheel spins up unseen by the
        filter until its slip saturates the model's contact too (half a second at a belief
        0.12 over the track, 2.5 rad/s off).

        Each sample is taken once, at the step it is new: a step that holds every sample it
        has had is a prediction (its innovation the held samples against it). Taken again
        at each step it was held over (at 1 kHz on the rig's 500 Hz encoders, twice), a
        sample's noise counted twice, and on paper 1's second case 1.1-1.4 % of the valid
        forces lay beyond 3 sigma against 0.7-0.9 % at 500 Hz. The running means of the
        innovations step by the time since the last update."""
        self._calibrate_radii(measurements, usable)
        measurements = self._at_model_radius(measurements)
        self._sensor_noise.update(measurements, self.measurement_ages_s, usable, self._dt_s)
        self._z = self._sensor_noise.variance
        self._since_update_s += self._dt_s
        every = usable is self._every_measurement and self.every_sample_new()
        if not every:  # the innovations against the prediction, as every step returns them
            innovation = (measurements - self.x[:SPEEDS])[usable]
            usable = usable & self.new_samples()[0]
            if not usable.any():
                self._follow_frictions()
                return innovation, math.nan
        step_s, self._since_update_s = self._since_update_s, 0.0
        used = self._all_speeds if every else np.flatnonzero(usable)
        lag = self.settings.measurement_lag_s * self._rates
        lag_variance = lag * lag
        prior = np.diag(self.p)[:SPEEDS].copy()
        frictions_move = (
            self.plant.roller_radius_m * abs(self.x[4]) >= self.tuning.friction_min_speed_mps
        )
        posterior = (
            np.empty(STATES),
            np.empty((STATES, STATES)),
            np.empty((4, 4)),
            np.empty(SPEEDS),
            np.empty(SPEEDS),
        )
        nis = kernel.update(
            self.x,
            self.p,
            measurements,
            used,
            self._z,
            lag_variance,
            self._constants,
            self._mu_bounds,
            frictions_move,
            posterior,
        )
        self.x, self.p, self._contacts, full_innovation, variance = posterior
        lost_weight = self._weights(step_s)[0]
        self.x, self.p, self._lost, taken = kernel.reacquire(
            self.x,
            self.p,
            self._lost,
            full_innovation,
            variance,
            usable,
            measurements,
            self._z + lag_variance,
            lost_weight,
            self.tuning.lost_wheel_sigmas,
            self.tuning.initial_friction_std**2,
        )
        if taken:
            self._contacts = self._contacts_at(self.x)
        self._detect_changes(full_innovation, variance, usable, step_s)
        self._consistency.update(full_innovation, variance, usable, step_s)
        self._follow_frictions()
        self._passed_noise = passed_noise(
            prior, self._z, lag_variance, self._consistency.usual_mean_square
        )
        return (full_innovation if every else innovation), nis

    def _follow_frictions(self) -> None:
        """The frictions' running means over ``T_mu`` and ``T_rate``, each step."""
        _, memory_weight, _, rate_weight = self._weights(self._dt_s)
        self._mean_mu = self._mean_mu + memory_weight * (self.x[SPEEDS:] - self._mean_mu)
        self._recent_mu = self._recent_mu + rate_weight * (self.x[SPEEDS:] - self._recent_mu)

    def _calibrate_radii(self, measurements: FloatArray, usable: np.ndarray) -> None:
        """Each wheel's radius against the roller's, from its new samples while it rolls
        freely (:mod:`~railobs.observers.radius`): the force its torque and inertia leave to
        the contact, ``(T - J_W domega_R/dt r_R / r_W) / r_W``, the wheel accelerating with
        the roller it rolls on."""
        if not usable[4]:
            return
        c = self._constants
        r_wheel, r_roller, j_wheel, fz = c[0], c[1], c[2], c[4]
        v = r_roller * measurements[4]
        slope = contact_point(0.0, v, fz, 0.3, (c[5], c[6], c[7], c[8], c[9], c[10]))[1]
        wheel_rate = self._rates[4] * r_roller / r_wheel
        force = (self._torques_nm - j_wheel * wheel_rate) / r_wheel
        z = self._z

        def variance() -> FloatArray:
            wheels = measurements[:4]
            return z[:4] / np.maximum(wheels * wheels, 1e-12) + z[4] / max(
                measurements[4] ** 2, 1e-12
            )

        self._radii_learnt.take(
            v, measurements, usable, self.new_samples(), force, (slope, self._saturated_n), variance
        )

    def _at_model_radius(self, measurements: FloatArray) -> FloatArray:
        return self._radii_learnt.at_model_radius(measurements)

    def _detect_changes(
        self, innovation: FloatArray, variance: FloatArray, usable: np.ndarray, step_s: float
    ) -> None:
        """The change test (compiled: :func:`~railobs.observers.ekf_mu_kernel.detect_changes`),
        over ``T_lost`` for a sudden change and ``T_change`` for a slower one: a wheel whose
        innovations' mean over either stands off 0 beyond the chi-square bound at
        ``change_false_alarm`` (3.29 deviations at 1e-3) has seen its friction, load or radius
        change; the roller's (it carries the sum of the four forces, and its encoder is twenty
        times finer) says that of every wheel. Such a wheel's friction is not observable, and
        at its limit its force not known (both gain ``sigma_prior``, the force along
        ``dFx/dmu0``), for ``T_change`` after the last alarm; then while its ``P``, its move
        from its running mean and its rate say so (:meth:`_friction_lag`): until it has
        re-converged. Over ``T_change``, and over ``T_lost`` beyond the bound at
        ``sudden_change_false_alarm``, the friction's variance goes back to at least the
        belief's too, so the filter follows the new one at once.

        Measured on paper 1's first case on a track of 0.1 with four sudden changes of 0.04
        (``tests/accuracy/test_friction_change.py``): the flag went off 4-38 ms after each
        change under every wheel observable at it (24-92 ms without the test), every valid
        friction more than 3 sigma off lay within those, and each force's valid ticks beyond
        3 sigma were 0.1-1.2 % (2.2-2.7 % without). On the same case without changes the
        friction was observable on 48 % of the ticks and the forces valid on 61 % (51 and
        68 % without the test). On white innovations the test alarms 0.22 times a
        wheel-second over ``T_lost`` and 0.07 over ``T_change`` (``test_observers``)."""
        changed = np.zeros(4, dtype=bool)
        p, windows = self.p.copy(), self._change_windows.copy()
        weights = self._weights(step_s)
        for k, weight in enumerate((weights[0], weights[2])):
            kernel.detect_changes(
                p,
                windows[k],
                innovation,
                variance,
                usable,
                weight,
                self._change_thresholds[k],
                self.tuning.initial_friction_std**2,
                changed,
            )
        self.p, self._change_windows = p, windows
        self._since_change_s = np.where(changed, 0.0, self._since_change_s + step_s)

    def _friction_lag(self) -> FloatArray:
        """How far each friction may lag the track's, ``(mu - m_rate) T_mu / T_rate``, with
        ``m_rate`` its running mean over ``T_rate``: its rate now times ``T_mu`` (a running
        mean's lag behind a ramp is the ramp's rate times its time constant). A filter that
        follows a friction moving faster than ``q_seen`` lets it follow lags it: braking at
        its limit on a friction rising 0.35 a second, the filter's rose 0.14 a second and
        stood 0.02-0.06 below, its force 1-3 N off against a deviation of 0.42 N, for 0.4 s.
        Part of the friction's deviation and, along ``dFx/dmu0``, of the force's. Over 0.1 s
        the rate's noise made a friction of 0.1 observable on 43 % of the ticks against 51 %
        without (paper 1's first case on that track); over 0.25 s, 50 %, and 48 % with the
        change test (:meth:`_detect_changes`); over 0.5 s a ramp's frictions were wrong
        while observable again."""
        return np.asarray(
            (self.x[SPEEDS:] - self._recent_mu)
            * (self.settings.uncertainty.mu_memory_s / self.tuning.friction_rate_time_s)
        )

    def _weights(self, dt_s: float) -> tuple[float, float, float, float]:
        """A sample's weight in the running means over ``T_lost``, ``T_mu``, ``T_change`` and
        ``T_rate`` at a step of ``dt_s`` (the service period's, computed once)."""
        if dt_s != self._weights_dt_s:
            self._weights_dt_s = dt_s
            self._weights_at_dt = (
                running_mean_weight(dt_s, self.tuning.lost_wheel_time_s),
                running_mean_weight(dt_s, self.settings.uncertainty.mu_memory_s),
                running_mean_weight(dt_s, self.tuning.change_time_s),
                running_mean_weight(dt_s, self.tuning.friction_rate_time_s),
            )
        return self._weights_at_dt

    def _measured_rates(self) -> FloatArray:
        """The speeds' rates over the last prediction: a wheel's encoder is half its window
        late, 2.5 ms, by 0.13 rad/s in a slip control's cycles (50 rad/s^2). Brought forward,
        the worst speed RMS over the sweep went 0.549 -> 0.542 %, the median 0.172 ->
        0.152 %, the roller's surface speed's worst error 0.24 -> 0.14 %."""
        return self._rates

    def _publish_for_loads(self, loads_n: FloatArray) -> None:
        """The friction published per wheel is the state's for the load its wheel module
        measures, where that is at hand (the wheel load's relative uncertainty then the load
        cell's), else for the nominal load (with ``epsilon_Fz``). The creep force depends on
        friction and load only as their product (:mod:`railobs.contact.polach`: ``F_x = mu F_z
        f(eps)``, ``eps ~ s / (mu F_z)``), so the filter's friction at the nominal load is the
        true friction times ``F_z / F_z,nominal``, exactly, and its speeds and forces do not
        depend on which load it is published for. A reading outside
        ``[1/2, 2]`` times the nominal load is not taken for the load (**assumed**)."""
        self._load_ratio, self._load_std_rel = kernel.published_loads(
            loads_n, self.wheel_load_n, self._load_stds
        )

    def _normal_forces_n(self) -> FloatArray:
        """The loads the frictions are published for (:meth:`_publish_for_loads`)."""
        return np.asarray(self.wheel_load_n / self._load_ratio)

    def _normal_force_std_rel(self) -> FloatArray:
        return self._load_std_rel

    def _estimates(self) -> FloatArray:
        """The wheels' own speeds (the filter's, at the model's radius, over ``1 + c``)."""
        return np.concatenate(
            (
                self.x[:4] / self._radius.scale,
                self.x[4:SPEEDS],
                self._load_ratio * self.x[SPEEDS:],
                self._contacts[:, 0],
                (self.plant.roller_radius_m * self.x[4],),
                self._radius.correction,
            )
        )

    def _settled(self) -> bool:
        return self._consistency.settled

    def _std(self) -> FloatArray:
        """From ``P`` scaled by the consistency, the speeds' with the output error that is
        not noise (:class:`~railobs.observers.uncertainty.Consistency`), the sensor noise
        beyond ``Z`` they pass on (:func:`~railobs.observers.uncertainty.passed_noise`) and
        what the measurement lag hides, ``(T_lag domega/dt)^2``; each creep force's along its
        partials ``g = dFx/d(omega_ij, omega_R, mu_ij)``, ``sigma_F^2 = g P g^T``, plus
        ``Fx^2`` where the slip's sign is not known within two of its deviations (near
        standstill Polach's force, saturated at a slip ratio of noise over ``v_min``, flips
        between ``+-mu F_z`` while the true force is small), the slip's deviation from ``P``
        and the speeds' excess (a wheel taken again from its encoder 0.27 rad/s off, 0.07 m/s
        before a stop, slid backwards in the model at 62 N against a true 3 N, said to 8 N:
        its excess said 0.7 rad/s, ``P`` 0.014); each friction's with the wheel load's uncertainty,
        ``(mu epsilon_Fz)^2`` (or the load cell's), with how far it has moved from its own
        running mean over ``T_mu`` (one on its way to a new friction lags it by about as much),
        and with how far it could be off at a slip two deviations nearer 0
        (:func:`~railobs.observers.ekf_mu_kernel._edge_std`): at the edge of adhesion a
        filter settles on the least friction that carries the force, sure of it, while the
        wheel may be rolling well inside it (braking at 0.36, a friction of 0.19 said to
        0.01); and ``sigma_prior`` where the wheel grips beyond its friction's limit
        (``grip_sigmas``): braking at a drop's friction, 0.19, when the track's rose to 0.36
        within 50 ms the wheel gripped again at the same force, its speeds hardly showed it,
        and the friction was said to 0.01-0.02 for 55 ms, up to 0.16 off; its innovations
        stood off by 3.7 deviations over ``T_lost``, short of the lost wheels' rule's 5.
        Compiled: :func:`~railobs.observers.ekf_mu_kernel.published_std`.

        Each wheel's radius correction's ``sigma_c`` (:mod:`~railobs.observers.radius`) is a
        slip velocity's, ``r_W omega sigma_c``: part of the slip's deviation, so of where the
        edge is looked for (a friction said to 0.018 at 0.31, 0.66 % of slip from a radius not
        yet learnt, was 0.405: the wheel rolled inside it), and of the force's,
        ``|dFx/dw| r_W omega sigma_c``. A wheel's own speed, the filter's over ``1 + c``, is
        as unsure as ``c`` where the model holds it to the roller's: ``omega sigma_c`` more
        (a correction learnt 0.05 % off put a wheel's speed beyond 3 sigma on 16 % of its
        valid ticks)."""
        return kernel.published_std(
            self.p,
            self._consistency.factor,
            self._consistency.excess,
            self._passed_noise,
            self.settings.measurement_lag_s,
            self._rates,
            self._contacts,
            self.x,
            self._mean_mu,
            self._constants,
            self._load_ratio,
            self._load_std_rel,
            self._radii,
            self._lost,
            (self.tuning.grip_sigmas, self.settings.uncertainty.mu_prior_std),
            self.plant.wheel_radius_m,
            self._radius.scale,
            self._radius.std,
            self._since_change_s,
            self.tuning.change_time_s,
            self._friction_lag(),
        )

    def _start_from(self, measurements: FloatArray, usable: np.ndarray) -> None:
        """The five speeds are measured directly: take them (the frictions start again
        from the belief, with its variance)."""
        measured = self._at_model_radius(measurements)
        self.x = np.concatenate((np.where(usable, measured, self.x[:SPEEDS]), self.x[SPEEDS:]))
        self._contacts = self._contacts_at(self.x)


def build(
    settings: ObserverSettings,
    plant: Plant,
    tuning: EkfMuTuning,
    initial_speed_mps: float,
    initial_mu0: float,
) -> EkfMu:
    """The registry's constructor (see :mod:`railobs.observers`)."""
    if not isinstance(plant, RunningGearPlant):
        raise TypeError("ekf-mu observes the running gear (plant A) only")
    return EkfMu(settings, plant.params, tuning, initial_speed_mps, initial_mu0)
