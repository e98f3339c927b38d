"""``ekf-pe``: paper 1's EKF on the running gear with a friction parameter estimator (Fig. 2).

The EKF estimates the five speeds of plant A (P1-10, ``C = I``) with the
friction coefficients ``mu_ij`` held; the parameter estimator (PE) corrects
those from the output error ``dy = y - y_hat`` (P1-11), as a PI law:

.. math::

    \\Delta_{ij} = s_{ij}\\,(p_{R}\\,dy_R - p_{W}\\,dy_{ij}), \\qquad
    s_{ij} = \\frac{1}{F_z} \\frac{\\partial \\hat F_{x,ij}}{\\partial \\mu_{ij}}

    \\hat\\mu_{ij} = \\mu_{belief} + k_P \\Delta_{ij} + k_I \\int \\Delta_{ij}\\,dt

``p_W``, ``p_R`` are paper 1's gains (leading/trailing). The factor
``s_ij``, the creep force's sensitivity to the friction coefficient, is ours:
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

The update is the Joseph form with a Cholesky solve. ``Q`` and ``Z`` are the
paper's tuned values (P1-13); ``Q`` is read as a continuous-time intensity,
``Q_d = Q h`` (read per step, the filter follows the encoders' noise into the
slip, whose creep force then swings by tens of newtons while coasting).
The creep forces reported after the update are the prior's, moved by the
update along their partials (first order: the update moves the slip by
~1e-4 m/s). Measurements are not brought forward by their lag
(``measurement_lag_s``): tried, it cost 0.03 points of speed error, the
wheels' slip changing too fast over the few milliseconds for a linear
extrapolation.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from scipy.linalg import lapack

from railobs.config import bounds
from railobs.contact.polach import FloatArray
from railobs.observers.base import Observer, ObserverSettings
from railobs.plants.base import Plant
from railobs.plants.running_gear import (
    INPUT_NAMES,
    STATE_NAMES,
    WHEELS,
    RunningGearParams,
    RunningGearPlant,
    assemble,
    wheel_contacts,
)


class EstimatorLaw(enum.Enum):
    """The two readings of paper 1's parameter estimator (MODELS.md sec. 6.1)."""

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


class EkfPe(Observer):
    """Paper 1's EKF + parameter estimator on plant A."""

    name = "ekf-pe"
    input_names = INPUT_NAMES
    measurement_names = STATE_NAMES
    estimate_names = (
        *STATE_NAMES,
        *(f"mu_{wheel}" for wheel in WHEELS),
        *(f"creep_force_{wheel}_n" for wheel in WHEELS),
        "reference_speed_mps",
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
        self._q_rate = np.diag(tuning.process_noise)
        self._q_step = self._q_rate * settings.period_s
        self._z = np.diag(tuning.measurement_noise)
        self._z_diagonal = np.array(tuning.measurement_noise)
        self._gain_wheel = [tuning.gain_leading_wheel] * 2 + [tuning.gain_trailing_wheel] * 2
        self._gain_roller = [tuning.gain_leading_roller] * 2 + [tuning.gain_trailing_roller] * 2
        self._mu_belief = initial_mu0
        wheel = initial_speed_mps / plant.wheel_radius_m
        self.x = np.array([wheel, wheel, wheel, wheel, initial_speed_mps / plant.roller_radius_m])
        self.p = np.eye(5) * tuning.initial_speed_variance
        self.mu = [initial_mu0] * 4
        self._integral = [0.0] * 4
        self._identity = np.eye(5)
        self._dt_s = settings.period_s
        self._contacts = wheel_contacts(self.x, self.mu, plant)
        self._forces = [c[0] for c in self._contacts]

    def _predict(self, dt_s: float, inputs: FloatArray) -> None:
        self._contacts = wheel_contacts(self.x, self.mu, self.plant)
        rate, jac = assemble(self.x, inputs, self._contacts, self.plant)
        w = jac * -dt_s
        w.flat[::6] += 1.0  # I - h J
        phi = _inverse(w)
        self.x = self.x + dt_s * (phi @ rate)
        q = self._q_step if dt_s == self.settings.period_s else self._q_rate * dt_s
        self.p = phi @ (self.p + q) @ phi.T
        self._dt_s = dt_s
        self._forces = [c[0] for c in self._contacts]

    def _correct(self, measurements: FloatArray, usable: np.ndarray) -> tuple[FloatArray, float]:
        prior = self.x
        if usable.all():
            innovation = measurements - prior
            gain, nis = self._gain_and_nis(self.p, self._z, self.p, innovation)
            self.x = prior + gain @ innovation
            i_kh = self._identity - gain
            self.p = i_kh @ self.p @ i_kh.T + (gain * self._z_diagonal) @ gain.T
            self._move_forces(self.x - prior)
            self._estimate_friction(innovation.tolist())
            return innovation, nis
        else:
            used = np.flatnonzero(usable)
            innovation = measurements[used] - prior[used]
            z_used = self._z[np.ix_(used, used)]
            gain, nis = self._gain_and_nis(
                self.p[np.ix_(used, used)], z_used, self.p[:, used], innovation
            )
            self.x = prior + gain @ innovation
            i_kh = self._identity.copy()
            i_kh[:, used] -= gain
            self.p = i_kh @ self.p @ i_kh.T + gain @ z_used @ gain.T
        dy = np.zeros(5)
        dy[usable] = innovation
        self._move_forces(self.x - prior)
        self._estimate_friction(dy.tolist())
        return innovation, nis

    @staticmethod
    def _gain_and_nis(
        p_used: FloatArray, z_used: FloatArray, p_cols: FloatArray, innovation: FloatArray
    ) -> tuple[FloatArray, float]:
        """``K = P H^T S^-1`` and ``r^T S^-1 r`` through one Cholesky factor of ``S``."""
        factor, info = lapack.dpotrf(p_used + z_used, lower=True)
        if info != 0:
            raise np.linalg.LinAlgError("ekf-pe: innovation covariance is not positive definite")
        gain = lapack.dpotrs(factor, p_cols.T, lower=True)[0].T
        whitened = lapack.dpotrs(factor, innovation, lower=True)[0]
        return gain, float(innovation @ whitened)

    def _move_forces(self, step: FloatArray) -> None:
        """Posterior creep forces, to first order from the prior's partials."""
        rW, rR = self.plant.wheel_radius_m, self.plant.roller_radius_m
        d = step.tolist()
        d_roller = rR * d[4]
        self._forces = [
            fx + d_w * (rW * d[i] - d_roller) + d_v * d_roller
            for i, (fx, d_w, d_v, _) in enumerate(self._contacts)
        ]

    def _estimate_friction(self, dy: list[float]) -> None:
        fz = self.plant.normal_force_n
        integral = self.tuning.law is EstimatorLaw.INTEGRAL
        low, high, belief = self.tuning.mu_min, self.tuning.mu_max, self._mu_belief
        mu, integrals = [], []
        for i, contact in enumerate(self._contacts):
            sensitivity = contact[3] / fz  # computed at the prior: uncorrelated with dy
            delta = sensitivity * (self._gain_roller[i] * dy[4] - self._gain_wheel[i] * dy[i])
            if integral:
                value = min(max(belief + self._integral[i] + delta * self._dt_s, low), high)
                integrals.append(value - belief)  # no wind-up at the bounds
            else:
                value = min(max(belief + delta, low), high)
                integrals.append(0.0)
            mu.append(value)
        self.mu, self._integral = mu, integrals

    def _estimates(self) -> FloatArray:
        return np.array(
            [*self.x.tolist(), *self.mu, *self._forces, self.plant.roller_radius_m * self.x[4]]
        )

    def _snapshot(self) -> object:
        # Every step rebinds these to new objects, never mutates them: references suffice.
        return self.x, self.p, self.mu, self._integral, self._forces

    def _restore(self, snapshot: object) -> None:
        self.x, self.p, self.mu, self._integral, self._forces = snapshot  # type: ignore[misc]


def _inverse(matrix: FloatArray) -> FloatArray:
    """LAPACK's LU inverse directly: ``numpy.linalg.inv`` costs ~3x more on a 5x5."""
    lu, pivots, info = lapack.dgetrf(matrix)
    if info != 0:
        raise np.linalg.LinAlgError("ekf-pe: singular transition (I - h J)")
    inverse, info = lapack.dgetri(lu, pivots)
    return inverse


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
