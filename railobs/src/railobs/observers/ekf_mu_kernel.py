"""``ekf-mu``'s prediction, update and standard deviations, compiled by Numba (the equations:
:mod:`.ekf_mu`).

The joint filter's state is the five speeds and the four wheels' frictions, ``x = (omega,
mu)``; a step is a few thousand floating-point operations on 9 x 9 matrices, where NumPy's
per-call cost was most of the work. As in :mod:`.ekf_pe_kernel`, the entry points'
signatures are explicit: compiled at import, never mid-loop.

The update takes any subset of the five speeds (``used``), with ``S = H P H^T + Z + L``
(``L`` the measurement lag's variance), factored by Cholesky, ``K = P H^T S^-1`` and the
Joseph form ``P^+ = (I - K H) P (I - K H)^T + K Z K^T``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import types

from railobs.compiled import compiled
from railobs.contact.polach import FloatArray
from railobs.observers.linalg_kernel import (
    cholesky,
    innovation_and_covariance,
    inverse,
    joseph_covariance,
    kalman_gain,
    sandwich,
)
from railobs.plants.running_gear_kernel import VECTOR, rates_and_jacobian

F8 = types.float64
MATRIX = types.float64[:, ::1]
SPEEDS = 5
STATES = 9


@compiled()
def _clip_frictions(x: FloatArray, mu_min: float, mu_max: float) -> None:
    for i in range(SPEEDS, STATES):
        x[i] = min(max(x[i], mu_min), mu_max)


@compiled(VECTOR, MATRIX, VECTOR, VECTOR, MATRIX, F8, types.UniTuple(F8, 2))
def predict(
    x: FloatArray,
    p: FloatArray,
    torques_nm: FloatArray,
    constants: FloatArray,
    q_rate: FloatArray,
    dt_s: float,
    mu_bounds: tuple[float, float],
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``x^- = x + h Phi f``, ``P^- = Phi (P + Q h) Phi^T`` with ``Phi = (I - h J)^-1`` (the
    frictions' own rate is zero); returns the prior state, its covariance, the speeds' rates
    and the contacts at ``x`` (a row a wheel: ``Fx, dFx/dw, dFx/dv, dFx/dmu0``)."""
    rate, speed_jacobian, contacts = rates_and_jacobian(
        x[:SPEEDS], torques_nm, x[SPEEDS:], constants
    )
    r_wheel, r_roller, j_wheel, j_roller = constants[0], constants[1], constants[2], constants[3]
    step_matrix = np.eye(STATES)
    for i in range(SPEEDS):
        for j in range(SPEEDS):
            step_matrix[i, j] -= dt_s * speed_jacobian[i, j]
    for i in range(4):
        step_matrix[i, SPEEDS + i] += dt_s * r_wheel * contacts[i, 3] / j_wheel
        step_matrix[4, SPEEDS + i] -= dt_s * r_roller * contacts[i, 3] / j_roller
    phi = inverse(step_matrix)
    x_prior = x.copy()
    rates = np.empty(SPEEDS)
    for i in range(STATES):
        step = 0.0
        for k in range(SPEEDS):
            step += phi[i, k] * rate[k]
        x_prior[i] += dt_s * step
        if i < SPEEDS:
            rates[i] = step
    _clip_frictions(x_prior, mu_bounds[0], mu_bounds[1])
    p_prior = sandwich(phi, p + q_rate * dt_s)
    return x_prior, p_prior, rates, contacts


@compiled(
    *(VECTOR, MATRIX, VECTOR, types.int64[:], VECTOR, VECTOR, VECTOR),
    *(types.UniTuple(F8, 2), types.boolean),
)
def update(
    x_prior: FloatArray,
    p_prior: FloatArray,
    measurements: FloatArray,
    used: np.ndarray,
    z_diagonal: FloatArray,
    lag_variance: FloatArray,
    constants: FloatArray,
    mu_bounds: tuple[float, float],
    frictions_move: bool,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, float]:
    """The update with the ``used`` speeds (indices); ``frictions_move``: whether the gain
    reaches the frictions (the Joseph form holds for any gain). Returns the posterior state
    and covariance, the contacts there, the innovations and their variances ``S_ii`` (of the
    used speeds, in their order) and the NIS; if ``S`` is not positive definite (only from a
    covariance gone non-finite) the state comes back NaN, for the base to reject."""
    n = used.size
    noise = z_diagonal + lag_variance
    innovation, s = innovation_and_covariance(x_prior, p_prior, measurements, used, noise)
    variances = np.empty(n)
    for a in range(n):
        variances[a] = s[a, a]
    factor = cholesky(s)
    if factor.size == 0:
        undefined = np.full(STATES, math.nan)
        return undefined, p_prior, np.full((4, 4), math.nan), innovation, variances, math.nan
    gain = kalman_gain(factor, p_prior, used)
    if not frictions_move:
        gain[SPEEDS:] = 0.0
    nis = 0.0
    whitened = innovation.copy()  # L^-1 r
    for i in range(n):
        for k in range(i):
            whitened[i] -= factor[i, k] * whitened[k]
        whitened[i] /= factor[i, i]
        nis += whitened[i] * whitened[i]
    x = x_prior.copy()
    for i in range(STATES):
        for a in range(n):
            x[i] += gain[i, a] * innovation[a]
    _clip_frictions(x, mu_bounds[0], mu_bounds[1])
    p = joseph_covariance(p_prior, gain, used, z_diagonal)
    contacts = rates_and_jacobian(x[:SPEEDS], np.zeros(4), x[SPEEDS:], constants)[2]
    return x, p, contacts, innovation, variances, nis


@compiled(MATRIX, F8, VECTOR, VECTOR, MATRIX, VECTOR, types.UniTuple(F8, 3))
def estimate_std(
    p: FloatArray,
    consistency_factor: float,
    excess: FloatArray,
    unheld_variance: FloatArray,
    contacts: FloatArray,
    x: FloatArray,
    geometry: tuple[float, float, float],
) -> FloatArray:
    """``sigma`` of every estimate (the equations: :meth:`railobs.observers.ekf_mu.EkfMu._std`):
    the five speeds, the four frictions, the four creep forces, the roller's surface speed;
    ``unheld_variance`` is what each speed's variance holds beyond ``P``'s and the excess,
    ``geometry`` is ``(r_W, r_R, epsilon_Fz)``."""
    r_wheel, r_roller, load_rel = geometry
    scale = consistency_factor * consistency_factor
    sigma = np.empty(14)
    for i in range(SPEEDS):
        sigma[i] = math.sqrt(p[i, i] * scale + excess[i] * excess[i] + unheld_variance[i])
    for i in range(4):
        load = load_rel * x[SPEEDS + i]
        sigma[5 + i] = math.sqrt(p[SPEEDS + i, SPEEDS + i] * scale + load * load)
        index = (i, 4, SPEEDS + i)
        g = (
            r_wheel * contacts[i, 1],
            r_roller * (contacts[i, 2] - contacts[i, 1]),
            contacts[i, 3],
        )
        variance = 0.0
        for a in range(3):
            for b in range(3):
                variance += g[a] * p[index[a], index[b]] * scale * g[b]
        shown = math.hypot(g[0] * excess[i], g[1] * excess[4])
        sigma[9 + i] = math.sqrt(variance + shown * shown)
    sigma[13] = r_roller * sigma[4]
    return sigma
