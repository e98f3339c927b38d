"""``ekf-pe``'s prediction and update, compiled by Numba (the equations: :mod:`.ekf_pe`).

A step of the filter is a few hundred floating-point operations on 5 x 5
matrices; as NumPy calls each costs a microsecond or more of overhead, so
the step runs here compiled, in loops (a test holds it to filterpy's EKF
to 1e-9). As in :mod:`railobs.plants.running_gear_kernel`, the entry
points' signatures are explicit: compiled at import, never mid-loop (so
they come last, after the helpers they call).

The update handles any subset of the five measurements: ``H`` selects the
``used`` rows, ``S = H P H^T + Z_used`` is factored by Cholesky, and

.. math::

    K = P H^T S^{-1}, \\quad x^+ = x^- + K r, \\quad
    P^+ = (I - K H) P^- (I - K H)^T + K Z_{used} K^T, \\quad
    \\mathrm{NIS} = r^T S^{-1} r
"""

from __future__ import annotations

import math

import numpy as np
from numba import types

from railobs.arrays import FloatArray
from railobs.compiled import compiled
from railobs.observers.linalg_kernel import (
    cholesky,
    cholesky_solve,
    innovation_and_covariance,
    inverse,
    joseph_covariance,
    kalman_gain,
    sandwich,
    times_vector,
)
from railobs.observers.uncertainty import friction_confidence_step, friction_std, passed_noise
from railobs.plants.running_gear_kernel import VECTOR, rates_and_jacobian, slip_and_std

F8 = types.float64
MATRIX = types.float64[:, ::1]
"""A C-ordered matrix: the observer's own covariances, gains and contacts."""
SLIP_SIGN_MARGIN = 2.0
"""A contact's slip velocity has a known sign while it is more than this many of its standard
deviations from 0."""


@compiled()
def _slip_sign_known(
    x: FloatArray, p: FloatArray, scale: float, i: int, radii: tuple[float, float]
) -> bool:
    """Whether wheel ``i``'s slip velocity ``w = r_W omega_i - r_R omega_R`` is further from 0
    than :data:`SLIP_SIGN_MARGIN` of its deviation from ``P c^2`` (``radii`` is ``(r_W,
    r_R)``). Not from the speeds' excess: a wheel driven at its friction's limit whose
    estimate lags its encoder still slips the way its torque drives it.
    Near standstill the speeds' noise straddles 0 and Polach's force, saturated at a slip
    ratio of noise over ``v_min``, flips between ``+-mu F_z``: neither its sign nor the
    friction it would show are known."""
    slip, deviation = slip_and_std(x, p, scale, i, radii)
    return abs(slip) > SLIP_SIGN_MARGIN * deviation


@compiled()
def _kalman_update(
    x_prior: FloatArray,
    p_prior: FloatArray,
    measurements: FloatArray,
    used: np.ndarray,
    z_diagonal: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, float, bool]:
    """Posterior state and covariance, innovation, NIS, whether ``S`` was positive definite."""
    n = used.size
    innovation, s = innovation_and_covariance(x_prior, p_prior, measurements, used, z_diagonal)
    factor = cholesky(s)
    if factor.size == 0:
        return x_prior, p_prior, innovation, math.nan, False
    gain = kalman_gain(factor, p_prior, used)
    whitened = cholesky_solve(factor, innovation.reshape(n, 1))
    nis = 0.0
    for a in range(n):
        nis += innovation[a] * whitened[a, 0]
    x_post = x_prior + times_vector(gain, innovation)
    p_post = joseph_covariance(p_prior, gain, used, z_diagonal)
    return x_post, p_post, innovation, nis, True


@compiled()
def _moved_forces(
    contacts: FloatArray, step: FloatArray, wheel_radius_m: float, roller_radius_m: float
) -> FloatArray:
    """Posterior creep forces, the prior's moved along their partials by the update's ``step``."""
    rW = wheel_radius_m
    d_roller = roller_radius_m * step[4]
    forces = np.empty(4)
    for i in range(4):
        fx, d_w, d_v = contacts[i, 0], contacts[i, 1], contacts[i, 2]
        forces[i] = fx + d_w * (rW * step[i] - d_roller) + d_v * d_roller
    return forces


@compiled()
def _estimate_friction(
    contacts: FloatArray,
    output_error: FloatArray,
    integrals: FloatArray,
    gains: FloatArray,
    belief: float,
    bounds: tuple[float, float],
    integral_law: bool,
    dt_s: float,
    normal_force_n: float,
) -> tuple[FloatArray, FloatArray]:
    """Paper 1's parameter estimator: the friction coefficients and the new integrals.

    ``gains`` is ``(p_W, p_R)`` per wheel (4 x 2); ``output_error`` is ``dy``
    with 0 where a measurement was not used; the sensitivity
    ``s_ij = dFx/dmu0 / Fz`` is the prior's (uncorrelated with ``dy``).
    """
    low, high = bounds
    mu = np.empty(4)
    new_integrals = np.empty(4)
    for i in range(4):
        sensitivity = contacts[i, 3] / normal_force_n
        delta = sensitivity * (gains[i, 1] * output_error[4] - gains[i, 0] * output_error[i])
        if integral_law:
            value = min(max(belief + integrals[i] + delta * dt_s, low), high)
            new_integrals[i] = value - belief  # no wind-up at the bounds
        else:
            value = min(max(belief + delta, low), high)
            new_integrals[i] = 0.0
        mu[i] = value
    return mu, new_integrals


PRIOR = types.Tuple((VECTOR, MATRIX, MATRIX, VECTOR, VECTOR))
""":func:`predict`'s outputs, filled in place: the prior state and covariance, the contacts,
the speeds' rates and the creep forces."""


@compiled(VECTOR, MATRIX, VECTOR, VECTOR, VECTOR, MATRIX, F8, PRIOR)
def predict(
    x: FloatArray,
    p: FloatArray,
    torques_nm: FloatArray,
    mu: FloatArray,
    constants: FloatArray,
    q_step: FloatArray,
    h_s: float,
    prior: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
) -> None:
    """``x^- = x + h Phi f``, ``P^- = Phi (P + Q_d) Phi^T`` with ``Phi = (I - h J)^-1``,
    into ``prior``: the prior state, its covariance, the contacts at ``x`` (a row a wheel:
    ``Fx, dFx/dw, dFx/dv, dFx/dmu0``), the rates ``(x^- - x) / h`` and the forces ``Fx``.
    The caller allocates them (cheaper than returning arrays to Python)."""
    x_prior, p_prior, contacts_out, rates, forces = prior
    rate, jac, contacts = rates_and_jacobian(x, torques_nm, mu, constants)
    phi = inverse(np.eye(5) - h_s * jac)
    x_prior[:] = x + h_s * times_vector(phi, rate)
    p_prior[:, :] = sandwich(phi, p + q_step)
    contacts_out[:, :] = contacts
    rates[:] = (x_prior - x) / h_s
    forces[:] = contacts[:, 0]


POSTERIOR = types.Tuple((VECTOR, MATRIX, *(VECTOR,) * 7))
""":func:`update`'s outputs, filled in place: the posterior state and covariance, the
creep forces, the frictions, the integrals, each measurement's innovation (0 where not
used), its prior variance ``P^-_ii``, ``(T_lag domega/dt)^2`` and their sum with ``Z_ii``
(what the innovation's variance is)."""


@compiled(
    *(VECTOR, MATRIX, VECTOR, types.int64[:], VECTOR, MATRIX, VECTOR, MATRIX, VECTOR),
    *(F8, types.UniTuple(F8, 2), types.boolean, F8, F8, VECTOR, F8, POSTERIOR),
)
def update(
    x_prior: FloatArray,
    p_prior: FloatArray,
    measurements: FloatArray,
    used: np.ndarray,
    z_diagonal: FloatArray,
    contacts: FloatArray,
    constants: FloatArray,
    gains: FloatArray,
    integrals: FloatArray,
    belief: float,
    bounds: tuple[float, float],
    integral_law: bool,
    belief_return_s: float,
    dt_s: float,
    rates: FloatArray,
    lag_s: float,
    posterior: tuple[FloatArray, ...],
) -> float:
    """The measurement update with the ``used`` measurements (indices), then the creep
    forces moved by it and the parameter estimator on its output error, into ``posterior``
    (:data:`POSTERIOR`); returns the NIS.

    If ``S`` is not positive definite the state, forces and frictions come back NaN: the
    observer base then keeps the last good step and flags it ``REJECTED``.
    """
    x_out, p_out, forces_out, mu_out, integrals_out = posterior[:5]
    output_error, prior, lag_variance, variance = posterior[5:]
    for i in range(5):
        lag = lag_s * rates[i]
        prior[i] = p_prior[i, i]
        lag_variance[i] = lag * lag
        variance[i] = prior[i] + z_diagonal[i] + lag_variance[i]  # what the lag hides too
    x, p, innovation, nis, positive = _kalman_update(
        x_prior, p_prior, measurements, used, z_diagonal
    )
    p_out[:, :] = p
    output_error[:] = 0.0
    for a in range(used.size):
        output_error[used[a]] = innovation[a]
    if not positive:  # only from a covariance gone non-finite: a step for the base to reject
        x_out[:] = math.nan
        forces_out[:] = mu_out[:] = integrals_out[:] = math.nan
        return nis
    x_out[:] = x
    forces_out[:] = _moved_forces(contacts, x - x_prior, constants[0], constants[1])
    held = math.exp(-dt_s / belief_return_s)
    mu, new_integrals = _estimate_friction(
        contacts,
        output_error,
        integrals * held,
        gains,
        belief,
        bounds,
        integral_law,
        dt_s,
        constants[4],
    )
    mu_out[:] = mu
    integrals_out[:] = new_integrals
    return nis


@compiled(VECTOR, MATRIX, F8, MATRIX, F8, types.UniTuple(F8, 2))
def observed_sensitivity(
    x: FloatArray,
    p: FloatArray,
    consistency_factor: float,
    contacts: FloatArray,
    normal_force_n: float,
    radii: tuple[float, float],
) -> FloatArray:
    """Each contact's ``s = (dFx/dmu0) / F_z`` as
    :class:`~railobs.observers.uncertainty.FrictionConfidence` takes it: 0 where the sign of
    its slip is not known (:func:`_slip_sign_known`), whose saturated force says nothing of
    the friction."""
    scale = consistency_factor * consistency_factor
    sensitivity = np.zeros(4)
    for i in range(4):
        if _slip_sign_known(x, p, scale, i, radii):
            sensitivity[i] = contacts[i, 3] / normal_force_n
    return sensitivity


@compiled(
    *(VECTOR, MATRIX, F8, MATRIX, F8, types.UniTuple(F8, 2), VECTOR, VECTOR, VECTOR, VECTOR),
    *(MATRIX, VECTOR, F8, VECTOR),
)
def confidence_step(
    x: FloatArray,
    p: FloatArray,
    consistency_factor: float,
    contacts: FloatArray,
    normal_force_n: float,
    radii: tuple[float, float],
    prior: FloatArray,
    z_diagonal: FloatArray,
    lag_variance: FloatArray,
    usual_mean_square: FloatArray,
    friction_state: FloatArray,
    mu: FloatArray,
    friction_weight: float,
    passed: FloatArray,
) -> None:
    """After the update (:data:`POSTERIOR` gives ``prior`` and ``lag_variance``): into
    ``passed`` the sensor noise each speed passes on
    (:func:`~railobs.observers.uncertainty.passed_noise`), and the friction confidence's step
    on ``friction_state`` with :func:`observed_sensitivity`
    (:func:`~railobs.observers.uncertainty.friction_confidence_step`), both in place."""
    passed[:] = passed_noise(prior, z_diagonal, lag_variance, usual_mean_square)
    sensitivity = observed_sensitivity(x, p, consistency_factor, contacts, normal_force_n, radii)
    friction_confidence_step(friction_state, sensitivity, mu, friction_weight)


@compiled(
    *(VECTOR, MATRIX, F8, VECTOR, VECTOR, MATRIX, VECTOR, VECTOR, VECTOR, VECTOR, VECTOR),
    *(types.UniTuple(F8, 3), types.boolean, types.UniTuple(F8, 3)),
)
def estimate_std(
    x: FloatArray,
    p: FloatArray,
    consistency_factor: float,
    excess: FloatArray,
    passed_noise: FloatArray,
    contacts: FloatArray,
    mu: FloatArray,
    observed_share: FloatArray,
    mean_mu: FloatArray,
    rates: FloatArray,
    z_diagonal: FloatArray,
    friction_stds: tuple[float, float, float],
    returns_to_belief: bool,
    geometry: tuple[float, float, float],
) -> FloatArray:
    """``sigma`` of every estimate (the equations: :meth:`railobs.observers.ekf_pe.EkfPe._std`):
    the five speeds, the four frictions, the four creep forces, the roller's surface speed.
    ``friction_stds`` and ``returns_to_belief`` are
    :class:`~railobs.observers.uncertainty.FrictionConfidence`'s, ``geometry``
    ``(r_W, r_R, T_lag)``. A creep force whose slip's sign is not known
    (:func:`_slip_sign_known`) may be anything within ``+-|Fx|``: its variance gains
    ``Fx^2``."""
    r_wheel, r_roller, lag_s = geometry
    scale = consistency_factor * consistency_factor
    g_wheel, g_roller, shown, d_mu = np.empty(4), np.empty(4), np.empty(4), np.empty(4)
    for i in range(4):
        g_wheel[i] = r_wheel * contacts[i, 1]
        g_roller[i] = r_roller * (contacts[i, 2] - contacts[i, 1])
        shown[i] = math.hypot(g_wheel[i] * excess[i], g_roller[i] * excess[4])
        d_mu[i] = contacts[i, 3]
    mu_std = friction_std(
        observed_share, mean_mu, mu, shown, d_mu, friction_stds, returns_to_belief
    )
    sigma = np.empty(14)
    for i in range(5):
        lag = lag_s * rates[i]
        variance = p[i, i] * scale + excess[i] * excess[i] + lag * lag + passed_noise[i]
        if i < 4:
            slip = d_mu[i] * mu_std[i] / (r_wheel * max(abs(contacts[i, 1]), 1e-9))
            variance += min(slip * slip, z_diagonal[i])
        sigma[i] = math.sqrt(variance)
    for i in range(4):
        sigma[5 + i] = mu_std[i]
        force_variance = (
            g_wheel[i] * g_wheel[i] * (p[i, i] * scale)
            + 2.0 * g_wheel[i] * g_roller[i] * (p[i, 4] * scale)
            + g_roller[i] * g_roller[i] * (p[4, 4] * scale)
            + shown[i] * shown[i]
            + (d_mu[i] * mu_std[i]) ** 2
        )
        if not _slip_sign_known(x, p, scale, i, (r_wheel, r_roller)):
            force_variance += contacts[i, 0] * contacts[i, 0]
        sigma[9 + i] = math.sqrt(force_variance)
    sigma[13] = r_roller * sigma[4]
    return sigma
