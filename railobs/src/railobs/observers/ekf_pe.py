"""``ekf-pe``: paper 1's EKF on the running gear with a friction parameter estimator (Fig. 2).

The EKF estimates the five speeds of plant A (P1-10, ``C = I``) with the
friction coefficients ``mu_ij`` held; the parameter estimator (PE) corrects
those from the output error ``dy = y - y_hat`` (P1-11), as a PI law:

.. math::

    \\Delta_{ij} = s_{ij}\\,(p_{R}\\,dy_R - p_{W}\\,dy_{ij}), \\qquad
    s_{ij} = \\frac{1}{F_z} \\frac{\\partial \\hat F_{x,ij}}{\\partial \\mu_{ij}}

    \\hat\\mu_{ij} = \\mu_{belief} + k_P \\Delta_{ij} + I_{ij}, \\qquad
    \\dot I_{ij} = k_I \\Delta_{ij} - I_{ij} / T_{return}

``p_W``, ``p_R`` are paper 1's gains (leading/trailing). ``T_return``
(``belief_return_s``, ours, **assumed** 1 s) is paper 1's remark made exact:
the estimator "changes the friction coefficient only by the minimally
required value that leads to dy = 0", i.e. it departs from the belief only
as far as the output error holds it. Without it (``inf``, a pure integral)
an estimate pulled down by a low-friction patch stays at the lowest value
that carries the later force (braking at 16 of 25 N after the second drop:
~0.25 against a true 0.3), since there the force hardly depends on the
friction; with it the estimate returns to the belief, and a wrong belief
(Case 3) is what it returns to (``docs/results.md``).

The factor ``s_ij``, the creep force's sensitivity to the friction coefficient, is ours:
paper 1's constant signs hold for one direction of the creep force only (a
lower friction makes a driven wheel faster than predicted but a braked wheel
slower), and a wheel at small slip (coasting) transmits a force that does not
depend on the friction, so it says nothing about it; ``s_ij`` carries the sign
and fades the correction out there.

Prediction over a step ``h`` is the linearly implicit (Rosenbrock) Euler
step, L-stable for the stiff slip mode at any service rate, with the
matching transition for the covariance (analytic Jacobian):

.. math::

    \\Phi = (I - h J)^{-1}, \\quad x^- = x + h \\Phi f(x, u, \\hat\\mu), \\quad
    P^- = \\Phi P \\Phi^T + Q

The update is the Joseph form with a Cholesky solve; both run compiled
(:mod:`.ekf_pe_kernel`). ``Q`` and ``Z`` are the paper's tuned values
(P1-13); ``Q`` is read as a continuous-time intensity, ``Q_d = Q h`` (read
per step, the filter follows the encoders' noise into the slip, whose creep
force then swings by tens of newtons while coasting).
The creep forces reported after the update are the prior's, moved by the
update along their partials (first order: the update moves the slip by
~1e-4 m/s). Measurements are not brought forward by their lag
(``measurement_lag_s``): tried, it cost 0.03 points of speed error, the
wheels' slip changing too fast over the few milliseconds for a linear
extrapolation.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from railobs.arrays import FloatArray
from railobs.config import bounds
from railobs.observers import ekf_pe_kernel as kernel
from railobs.observers.adhesion import with_adhesion
from railobs.observers.base import Observer, ObserverSettings
from railobs.observers.uncertainty import Consistency, FrictionConfidence, running_mean_weight
from railobs.plants.base import Plant
from railobs.plants.running_gear import (
    INPUT_NAMES,
    STATE_NAMES,
    WHEELS,
    RunningGearParams,
    RunningGearPlant,
)
from railobs.plants.running_gear_kernel import rates_and_jacobian


class EstimatorLaw(enum.Enum):
    """The two readings of paper 1's parameter estimator (docs/model.md sec. 6.1)."""

    INTEGRAL = "integral"
    """``P`` as the integral gain: the friction moves until the output error vanishes."""
    PROPORTIONAL = "proportional"
    """``P`` as a static gain around the initial belief ("linear, time-invariant feedback")."""


@dataclass(frozen=True)
class EkfPeTuning:
    """The 14 tuner variables of paper 1 (P1-12) and the estimator's law."""

    process_noise: tuple[float, ...] = (0.1, 0.1, 0.0006, 0.0001, 0.001)
    """Diagonal of ``Q`` (P1-13), (rad/s)^2 per second."""
    measurement_noise: tuple[float, ...] = (0.9, 0.8, 0.08, 0.1, 1e-5)
    """Diagonal of ``Z`` (P1-13), (rad/s)^2."""
    gain_leading_wheel: float = 0.6
    gain_leading_roller: float = 1.0
    gain_trailing_wheel: float = 0.8
    gain_trailing_roller: float = 1.5
    law: EstimatorLaw = EstimatorLaw.INTEGRAL
    mu_min: float = field(default=0.02, metadata=bounds(gt=0))
    mu_max: float = field(default=1.0, metadata=bounds(gt=0))
    belief_return_s: float = field(default=1.0, metadata=bounds(gt=0, infinite=True))
    """Integral law: the time constant with which the friction estimate returns to the
    initial belief where the output error does not hold it off (``inf``: never)."""
    initial_speed_variance: float = field(default=0.1, metadata=bounds(gt=0))
    """Initial ``P`` diagonal, (rad/s)^2."""

    TUNED: ClassVar[tuple[str, ...]] = (
        "process_noise",
        "measurement_noise",
        "gain_leading_wheel",
        "gain_leading_roller",
        "gain_trailing_wheel",
        "gain_trailing_roller",
    )
    """Paper 1's 14 tuner variables (P1-12)."""


ESTIMATE_NAMES = (
    *STATE_NAMES,
    *(f"mu_{wheel}" for wheel in WHEELS),
    *(f"creep_force_{wheel}_n" for wheel in WHEELS),
    "reference_speed_mps",
)
"""The running gear's estimates, before the utilised adhesions (:mod:`.adhesion`)."""


class EkfPe(Observer):
    """Paper 1's EKF + parameter estimator on plant A."""

    name = "ekf-pe"
    input_names = INPUT_NAMES
    measurement_names = STATE_NAMES
    estimate_names = with_adhesion(ESTIMATE_NAMES)
    snapshot_attributes = (
        *("x", "p", "mu", "_integral", "_forces", "_contacts", "_rates"),
        *("_friction_confidence.state", "_consistency.state", "_passed_noise"),
    )

    def __init__(
        self,
        settings: ObserverSettings,
        plant: RunningGearParams,
        tuning: EkfPeTuning,
        initial_speed_mps: float,
        initial_mu0: float,
    ) -> None:
        super().__init__(settings)
        if len(tuning.process_noise) != 5 or len(tuning.measurement_noise) != 5:
            raise ValueError("ekf-pe: process_noise and measurement_noise need 5 values each")
        self.plant = plant
        self.tuning = tuning
        self._constants = plant.kernel_constants
        self._q_rate = np.diag(tuning.process_noise)
        self._q_step = self._q_rate * settings.period_s
        self._z_diagonal = np.array(tuning.measurement_noise)
        self._gains = np.array(
            [[tuning.gain_leading_wheel, tuning.gain_leading_roller]] * 2
            + [[tuning.gain_trailing_wheel, tuning.gain_trailing_roller]] * 2
        )
        self._mu_bounds = (tuning.mu_min, tuning.mu_max)
        self._integral_law = tuning.law is EstimatorLaw.INTEGRAL
        self._mu_belief = initial_mu0 if settings.belief_mu0 is None else settings.belief_mu0
        wheel = initial_speed_mps / plant.wheel_radius_m
        self.x = np.array([wheel, wheel, wheel, wheel, initial_speed_mps / plant.roller_radius_m])
        self.p = np.eye(5) * tuning.initial_speed_variance
        self.mu = np.full(4, initial_mu0)
        self._integral = self.mu - self._mu_belief  # the integral law starts at the estimate
        self._all_measurements = np.arange(5)
        self._dt_s = settings.period_s
        self._contacts = rates_and_jacobian(self.x, np.zeros(4), self.mu, self._constants)[2]
        self._forces = self._contacts[:, 0].copy()
        self.wheel_load_n = plant.normal_force_n
        holds = self._integral_law and math.isinf(tuning.belief_return_s)
        self._friction_confidence = FrictionConfidence(
            self.mu, settings.uncertainty, returns_to_belief=not holds
        )
        # The paper's Q keeps P ~1e-5 (rad/s)^2 against a Z of 0.04: the filter follows its
        # model, and what that model misses (a friction it has wrong, under braking) shows only
        # in the innovations' mean, hidden in noise 7x larger. Every offset counts: gated at
        # 3 deviations, a wheel 0.06 rad/s off was said within 0.03 (sweep case 2).
        self._consistency = Consistency(5, settings.uncertainty, bias_margin=1.0)
        self._passed_noise = np.zeros(5)
        """The sensor noise beyond ``Z`` each speed's estimate passes on
        (:func:`~railobs.observers.uncertainty.passed_noise`)."""
        self._rates = np.zeros(5)
        self._radii = (plant.wheel_radius_m, plant.roller_radius_m)
        self._std_geometry = (*self._radii, settings.measurement_lag_s)

    def _predict(self, dt_s: float, inputs: FloatArray) -> None:
        q = self._q_step if dt_s == self.settings.period_s else self._q_rate * dt_s
        prior = (np.empty(5), np.empty((5, 5)), np.empty((4, 4)), np.empty(5), np.empty(4))
        kernel.predict(self.x, self.p, inputs, self.mu, self._constants, q, dt_s, prior)
        self.x, self.p, self._contacts, self._rates, self._forces = prior
        self._dt_s = dt_s

    def _correct(self, measurements: FloatArray, usable: np.ndarray) -> tuple[FloatArray, float]:
        every = usable is self._every_measurement
        used = self._all_measurements if every else np.flatnonzero(usable)
        posterior: tuple[FloatArray, ...] = (
            np.empty(5),
            np.empty((5, 5)),
            *(np.empty(k) for k in (4, 4, 4, 5, 5, 5, 5)),
        )
        nis = kernel.update(
            self.x,
            self.p,
            measurements,
            used,
            self._z_diagonal,
            self._contacts,
            self._constants,
            self._gains,
            self._integral,
            self._mu_belief,
            self._mu_bounds,
            self._integral_law,
            self.tuning.belief_return_s,
            self._dt_s,
            self._rates,
            self.settings.measurement_lag_s,
            posterior,
        )
        self.x, self.p, self._forces, self.mu, self._integral = posterior[:5]
        innovation, prior, lag_variance, variance = posterior[5:]
        self._consistency.update(innovation, variance, usable, self._dt_s)
        passed, friction = np.empty(5), self._friction_confidence.state.copy()
        kernel.confidence_step(
            self.x,
            self.p,
            self._consistency.factor,
            self._contacts,
            self.wheel_load_n,
            self._radii,
            prior,
            self._z_diagonal,
            lag_variance,
            self._consistency.usual_mean_square,
            friction,
            self.mu,
            running_mean_weight(self._dt_s, self.settings.uncertainty.mu_memory_s),
            passed,
        )
        self._passed_noise, self._friction_confidence.state = passed, friction
        return (innovation if every else innovation[used]), nis

    def _estimates(self) -> FloatArray:
        return np.concatenate(
            (self.x, self.mu, self._forces, (self.plant.roller_radius_m * self.x[4],))
        )

    def _settled(self) -> bool:
        return self._consistency.settled

    def _std(self) -> FloatArray:
        """The speeds' variance is ``P``'s scaled by the filter's consistency ``c`` (its least
        consistent channel's), plus the output error that is not noise (its ``excess``),
        plus the sensor noise beyond ``Z`` the estimate passes on
        (:func:`~railobs.observers.uncertainty.passed_noise`),
        plus what the measurement lag hides, ``(T_lag domega/dt)^2``, plus for a wheel what
        the friction's uncertainty does to its slip at the force it transmits,
        ``(dFx/dmu0 sigma_mu / (r_W dFx/dw))^2``, at most the wheel encoder's own ``Z``.
        The friction's is :class:`~railobs.observers.uncertainty.FrictionConfidence`'s, an
        estimate that returns to its belief unless it holds none (the integral law with
        ``belief_return_s = inf``); a contact whose slip's sign the speeds cannot tell
        (within two deviations of 0: near standstill) adds nothing to the friction observed.
        Each creep force's follows from both along its partials:
        ``sigma_F^2 = g P g^T + (dFx/dmu0 sigma_mu)^2`` with
        ``g = dFx/d(omega_ij, omega_R) = (r_W dFx/dw, r_R (dFx/dv - dFx/dw))``, plus
        ``Fx^2`` where the slip's sign is not known (Polach's force, saturated at a slip
        ratio of noise over ``v_min``, flips between ``+-mu F_z`` at standstill).
        Compiled: :func:`~railobs.observers.ekf_pe_kernel.estimate_std`.
        """
        confidence = self._friction_confidence
        return kernel.estimate_std(
            self.x,
            self.p,
            self._consistency.factor,
            self._consistency.excess,
            self._passed_noise,
            self._contacts,
            self.mu,
            confidence.observed_share,
            confidence.mean_mu,
            self._rates,
            self._z_diagonal,
            confidence.stds,
            confidence.returns_to_belief,
            self._std_geometry,
        )

    def _start_from(self, measurements: FloatArray, usable: np.ndarray) -> None:
        """The five speeds are measured directly (``C = I``): take them, and the creep
        forces of that slip."""
        self.x = np.where(usable, measurements, self.x)
        self._contacts = rates_and_jacobian(self.x, np.zeros(4), self.mu, self._constants)[2]
        self._forces = self._contacts[:, 0].copy()


def build(
    settings: ObserverSettings,
    plant: Plant,
    tuning: EkfPeTuning,
    initial_speed_mps: float,
    initial_mu0: float,
) -> EkfPe:
    """The registry's constructor (see :mod:`railobs.observers`)."""
    if not isinstance(plant, RunningGearPlant):
        raise TypeError("ekf-pe observes the running gear (plant A) only")
    return EkfPe(settings, plant.params, tuning, initial_speed_mps, initial_mu0)
