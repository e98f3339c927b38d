r"""Fitting LuGre's parameters to Polach's creep-force law (paper 3, eq. 12-14).

The quasi-static distributed LuGre form (P3-8) is matched to Polach's law
over a grid of vehicle speeds ``v_i``, slip ratios ``s_j`` and track
conditions ``k`` (Polach's full-scale dry and wet sets), with
``mu_s = mu0_k`` and ``mu_c = A_k mu0_k``:

.. math::

    \min_{\sigma_0, \sigma_1, \sigma_2, v_s, \gamma} \sum_{i,j,k}
        \Big(\frac{F_{Polach}(s_j v_i, v_i; k)}{F_z} - \frac{F_{QSL}(s_j v_i, s_j; k)}{F_z}\Big)^2
                                                                           (P3-14)

by the Nelder-Mead simplex method, in the logarithms of the parameters so
that they stay positive. Two parameters are held rather than fitted:

- the contact length ``L``, because (P3-8) depends on ``sigma0`` and ``L``
  only through ``sigma0 L``;
- the bristle damping ``sigma1``, because a steady-state curve hardly
  identifies it: fitted freely on the default grid it collapses to ~1e-15 for
  an RMS residual of 0.0418 against 0.0422 when held at 0.2 s/m. It matters
  only dynamically, so it stays the parameter file's (documented) choice.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import minimize

from railobs.arrays import FloatArray
from railobs.contact.lugre import LuGreParams, quasi_static_force
from railobs.contact.polach import (
    POLACH_2005_DRY,
    POLACH_2005_WET,
    FullScaleCondition,
    FullScaleContact,
    creep_force,
)

DEFAULT_SPEEDS_MPS = (2.0, 5.0, 10.0, 15.0, 20.0, 25.0)
DEFAULT_SLIP_RATIOS = tuple(np.geomspace(1e-3, 0.3, 25))
DEFAULT_CONDITIONS = (POLACH_2005_DRY, POLACH_2005_WET)

# The tyre literature's values (Canudas de Wit & Tsiotras 1999) where the fit starts; sigma0 is
# scaled from their 0.25 m tyre patch to the contact length held in the fit.
LITERATURE_SIGMA0_L = 40.0 * 0.25
LITERATURE_SIGMA2_S_PER_M = 0.0018
LITERATURE_STRIBECK_VELOCITY_MPS = 12.5
LITERATURE_STRIBECK_EXPONENT = 0.5


@dataclass(frozen=True)
class LuGreFit:
    """The fitted parameters and how well they match Polach's law."""

    params: LuGreParams
    rms_residual: float
    """RMS of the adhesion coefficient difference over the grid (dimensionless)."""
    max_residual: float
    iterations: int
    converged: bool


def adhesion_grids(
    contact: FullScaleContact,
    wheel_load_n: float,
    speeds_mps: tuple[float, ...],
    slip_ratios: tuple[float, ...],
    conditions: tuple[FullScaleCondition, ...],
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Polach's adhesion ``Fx/Fz`` on the grid, with the grid's ``vr``, ``s``, ``mu_s``, ``mu_c``.

    Every array is shaped ``(conditions, speeds, slips)``.
    """
    v = np.asarray(speeds_mps)[None, :, None]
    s = np.asarray(slip_ratios)[None, None, :]
    mu_s = np.array([c.mu0 for c in conditions])[:, None, None]
    mu_c = np.array([c.mu0 * c.friction_ratio_A for c in conditions])[:, None, None]
    vr = s * v
    target = np.stack(
        [
            creep_force(vr[0], v[0], wheel_load_n, c.mu0, contact.at(c.mu0)) / wheel_load_n
            for c in conditions
        ]
    )
    shape = target.shape
    return (
        target,
        np.broadcast_to(vr, shape),
        np.broadcast_to(s, shape),
        np.broadcast_to(mu_s, shape),
        np.broadcast_to(mu_c, shape),
    )


def literature_start(held: LuGreParams) -> LuGreParams:
    """The fit's start: the tyre literature's values; ``sigma1`` and ``L`` from ``held``."""
    return replace(
        held,
        sigma0_per_m=LITERATURE_SIGMA0_L / held.contact_length_m,
        sigma2_s_per_m=LITERATURE_SIGMA2_S_PER_M,
        stribeck_velocity_mps=LITERATURE_STRIBECK_VELOCITY_MPS,
        stribeck_exponent=LITERATURE_STRIBECK_EXPONENT,
    )


def fit_lugre(
    contact: FullScaleContact,
    wheel_load_n: float,
    initial: LuGreParams,
    *,
    speeds_mps: tuple[float, ...] = DEFAULT_SPEEDS_MPS,
    slip_ratios: tuple[float, ...] = DEFAULT_SLIP_RATIOS,
    conditions: tuple[FullScaleCondition, ...] = DEFAULT_CONDITIONS,
    max_iterations: int = 5000,
) -> LuGreFit:
    """Nelder-Mead fit of ``sigma0, sigma2, v_s, gamma`` from ``initial`` (sigma1, L held)."""
    target, vr, s, mu_s, mu_c = adhesion_grids(
        contact, wheel_load_n, speeds_mps, slip_ratios, conditions
    )

    def with_logs(logs: FloatArray) -> LuGreParams:
        sigma0, sigma2, vs, gamma = np.exp(logs)
        return replace(
            initial,
            sigma0_per_m=float(sigma0),
            sigma2_s_per_m=float(sigma2),
            stribeck_velocity_mps=float(vs),
            stribeck_exponent=float(gamma),
        )

    def residual(params: LuGreParams) -> FloatArray:
        model = quasi_static_force(vr, s, 1.0, mu_s, mu_c, params)
        return np.asarray(model - target, dtype=float)

    def cost(logs: FloatArray) -> float:
        return float(np.sum(residual(with_logs(logs)) ** 2))

    start = np.log(
        [
            initial.sigma0_per_m,
            initial.sigma2_s_per_m,
            initial.stribeck_velocity_mps,
            initial.stribeck_exponent,
        ]
    )
    result = minimize(
        cost,
        start,
        method="Nelder-Mead",
        options={
            "maxiter": max_iterations,
            "maxfev": 2 * max_iterations,
            "xatol": 1e-7,
            "fatol": 1e-12,
        },
    )
    fitted = with_logs(result.x)
    error = residual(fitted)
    return LuGreFit(
        params=fitted,
        rms_residual=float(np.sqrt(np.mean(error**2))),
        max_residual=float(np.max(np.abs(error))),
        iterations=int(result.nit),
        converged=bool(result.success),
    )
