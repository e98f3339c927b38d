"""Plant D's right-hand side and Jacobian, compiled by Numba for the simulator's steps.

The model of :mod:`railobs.plants.four_axle` at one state, each axle's contact from
:func:`railobs.contact.lugre_kernel.lumped_point` and its drive's envelope from
:func:`railobs.plants.drive_kernel.envelope`. The running resistance is evaluated before
the call and passed in; the rest (four drives and contacts, the load each carries, the rates
and their Jacobian) is here, where in Python it cost ~0.6 ms a step's stage.
"""

from __future__ import annotations

import numpy as np
from numba import types

from railobs.arrays import FloatArray
from railobs.compiled import compiled
from railobs.contact.lugre_kernel import lumped_point
from railobs.plants.drive_kernel import envelope

AXLES = 4
SPEED, DISTANCE, BRISTLES = AXLES, AXLES + 1, AXLES + 2
VECTOR = types.float64[:]
F8 = types.float64


@compiled(VECTOR, VECTOR, VECTOR, VECTOR, F8, F8, VECTOR)
def rates_and_jacobian(
    x: FloatArray,
    commands_nm: FloatArray,
    mu_s: FloatArray,
    mu_c: FloatArray,
    resistance_n: float,
    resistance_slope: float,
    constants: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``dx/dt``, its Jacobian, each axle's adhesion ``a_k`` and its load ``F_z,k``.

    ``commands_nm``: each drive's torque command, clipped to its envelope here;
    ``constants``: :meth:`FourAxleParams.kernel_constants`: ``R, J, M, n_g, M g / 4``, the
    load shifts ``c_1..4``, LuGre's ``sigma0, sigma1, sigma2, v_s, gamma, v_eps``, then the
    drive's ``T_max, P_max``.
    """
    radius, inertia, mass, gear, static = (
        constants[0], constants[1], constants[2], constants[3], constants[4],
    )  # fmt: skip
    shift = np.empty(AXLES)
    for k in range(AXLES):
        shift[k] = constants[5 + k]
    s0, s1, s2, vs, gamma, veps = (
        constants[9], constants[10], constants[11], constants[12], constants[13], constants[14],
    )  # fmt: skip
    max_torque, max_power = constants[15], constants[16]
    n = 2 * AXLES + 2
    torques_nm = np.empty(AXLES)
    torque_slopes = np.empty(AXLES)
    for k in range(AXLES):
        torques_nm[k], torque_slopes[k] = envelope(
            commands_nm[k], x[k], gear, max_torque, max_power
        )
    adhesion = np.empty(AXLES)
    pdot = np.empty(AXLES)
    dpdot_dvr = np.empty(AXLES)
    dpdot_dp = np.empty(AXLES)
    da_dvr = np.empty(AXLES)
    da_dp = np.empty(AXLES)
    v = x[SPEED]
    for k in range(AXLES):
        point = lumped_point(
            radius * x[k] - v, x[BRISTLES + k], mu_s[k], mu_c[k], s0, s1, s2, vs, gamma, veps
        )
        pdot[k], adhesion[k], dpdot_dvr[k], dpdot_dp[k], da_dvr[k], da_dp[k] = point
    denominator = 1.0 - (adhesion * shift).sum()
    effort = static * adhesion.sum() / denominator
    normal = static + shift * effort
    force = adhesion * normal

    rate = np.empty(n)
    for k in range(AXLES):
        rate[k] = (gear * torques_nm[k] - radius * force[k]) / inertia
        rate[BRISTLES + k] = pdot[k]
    rate[SPEED] = (effort - resistance_n) / mass
    rate[DISTANCE] = v

    # d a_k / dx: through vr_k = R omega_k - v and through p_k
    da = np.zeros((AXLES, n))
    for k in range(AXLES):
        da[k, k] = da_dvr[k] * radius
        da[k, SPEED] = -da_dvr[k]
        da[k, BRISTLES + k] = da_dp[k]
    d_effort = np.zeros(n)
    for k in range(AXLES):
        d_effort += normal[k] * da[k]
    d_effort /= denominator
    jac = np.zeros((n, n))
    for k in range(AXLES):
        d_force = normal[k] * da[k] + adhesion[k] * shift[k] * d_effort
        jac[k] = -radius * d_force / inertia
        jac[k, k] += gear * torque_slopes[k] / inertia
        row = BRISTLES + k
        jac[row, k] = dpdot_dvr[k] * radius
        jac[row, SPEED] = -dpdot_dvr[k]
        jac[row, row] = dpdot_dp[k]
    jac[SPEED] = d_effort / mass
    jac[SPEED, SPEED] -= resistance_slope / mass
    jac[DISTANCE, SPEED] = 1.0
    return rate, jac, adhesion, normal
