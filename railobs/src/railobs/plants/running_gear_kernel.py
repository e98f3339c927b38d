"""Plant A's right-hand side and Jacobian, compiled by Numba for the fixed-rate paths.

The model of :mod:`railobs.plants.running_gear` (P1-9) at one state, with
each wheel's contact from :func:`railobs.contact.polach.creep_force_point`.
On five states NumPy's per-call cost is most of the work, so the observers'
and the simulator's steps run this compiled. The signatures are explicit, so
compiling happens at import (``cache=True``: once, then loaded from
``__pycache__``), never in the middle of a fixed-rate loop; an argument of
another type is a ``TypeError``.

The Jacobian is an arrowhead: each wheel couples only to itself and the
roller, with ``dFx/domega_ij = r_W dFx/dw`` and
``dFx/domega_R = r_R (dFx/dv - dFx/dw)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import types

from railobs.arrays import FloatArray
from railobs.compiled import compiled
from railobs.contact.polach_kernel import contact_point

VECTOR = types.float64[:]
"""A float array of any layout (a row of a series is one)."""


@compiled(VECTOR, VECTOR, VECTOR, VECTOR)
def rates_and_jacobian(
    x: FloatArray, torques_nm: FloatArray, mu0: FloatArray, constants: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``dx/dt``, its Jacobian ``d(dx/dt)/dx`` and the contacts (4 x 4, a row a wheel).

    ``constants`` is :attr:`RunningGearParams.kernel_constants`:
    ``r_W, r_R, J_W, J_R, F_z`` then the contact's ``point_constants``.
    """
    rW, rR, JW, JR, fz = constants[0], constants[1], constants[2], constants[3], constants[4]
    polach = (constants[5], constants[6], constants[7], constants[8], constants[9], constants[10])
    v = rR * x[4]
    contacts = np.empty((4, 4))
    rate = np.empty(5)
    jac = np.zeros((5, 5))
    roller_force = 0.0
    roller_slope = 0.0
    for i in range(4):
        fx, d_w, d_v, d_mu0 = contact_point(rW * x[i] - v, v, fz, mu0[i], polach)
        contacts[i, 0], contacts[i, 1], contacts[i, 2], contacts[i, 3] = fx, d_w, d_v, d_mu0
        d_wheel = d_w * rW
        d_roller = rR * (d_v - d_w)
        rate[i] = (torques_nm[i] - rW * fx) / JW
        jac[i, i] = -rW * d_wheel / JW
        jac[i, 4] = -rW * d_roller / JW
        jac[4, i] = rR * d_wheel / JR
        roller_force += fx
        roller_slope += d_roller
    rate[4] = rR * roller_force / JR
    jac[4, 4] = rR * roller_slope / JR
    return rate, jac, contacts


@compiled()
def slip_and_std(
    x: FloatArray, p: FloatArray, scale: float, i: int, radii: tuple[float, float]
) -> tuple[float, float]:
    """Wheel ``i``'s slip velocity ``w = r_W omega_i - r_R omega_R`` at the speeds ``x`` and its
    deviation from their covariance ``P`` (scaled by ``scale``), ``sqrt(c P c^T)`` with
    ``c = (r_W, -r_R)`` on ``(omega_i, omega_R)``; ``radii`` is ``(r_W, r_R)``."""
    r_wheel, r_roller = radii
    slip = r_wheel * x[i] - r_roller * x[4]
    wheel, roller = r_wheel * r_wheel * p[i, i], r_roller * r_roller * p[4, 4]
    variance = scale * (wheel - 2.0 * r_wheel * r_roller * p[i, 4] + roller)
    return slip, math.sqrt(max(variance, 0.0))
