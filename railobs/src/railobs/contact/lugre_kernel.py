"""The lumped LuGre contact at one state, compiled by Numba for the simulator's steps.

:func:`railobs.contact.lugre.lumped_contact` is this with its parameters named; plant D's
kernel (:mod:`railobs.plants.four_axle_kernel`) calls it for each axle.
"""

from __future__ import annotations

import math

from numba import types

from railobs.compiled import compiled

F8 = types.float64


@compiled(F8, F8, F8, F8, F8, F8, F8, F8, F8, F8)
def lumped_point(
    vr: float,
    p: float,
    mu_s: float,
    mu_c: float,
    sigma0: float,
    sigma1: float,
    sigma2: float,
    stribeck_velocity: float,
    stribeck_exponent: float,
    regularisation: float,
) -> tuple[float, float, float, float, float, float]:
    """``(dp/dt, a, d(dp/dt)/dvr, d(dp/dt)/dp, da/dvr, da/dp)`` of (P3-4, P3-5) per unit load,
    ``|vr|`` regularised as ``sqrt(vr^2 + v_eps^2)``."""
    magnitude = math.sqrt(vr * vr + regularisation * regularisation)
    ratio = (magnitude / stribeck_velocity) ** stribeck_exponent
    decay = math.exp(-ratio)
    h = mu_c + (mu_s - mu_c) * decay
    f = magnitude / h
    pdot = vr - sigma0 * f * p
    dmagnitude_dvr = vr / magnitude
    dh_dvr = (-(mu_s - mu_c) * decay * stribeck_exponent * ratio / magnitude) * dmagnitude_dvr
    df_dvr = dmagnitude_dvr / h - magnitude * dh_dvr / (h * h)
    dpdot_dvr = 1.0 - sigma0 * p * df_dvr
    dpdot_dp = -sigma0 * f
    adhesion = sigma0 * p + sigma1 * pdot + sigma2 * vr
    return (
        pdot,
        adhesion,
        dpdot_dvr,
        dpdot_dp,
        sigma1 * dpdot_dvr + sigma2,
        sigma0 + sigma1 * dpdot_dp,
    )
