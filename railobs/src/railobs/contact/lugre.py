"""LuGre dynamic friction (paper 3, eq. 4-8) in lumped, distributed and quasi-static form.

``vr = R omega - v`` is the relative (slip) velocity, ``p`` the bristle state (m).

.. math::

    h(v_r) = \\mu_c + (\\mu_s - \\mu_c) e^{-|v_r / v_s|^\\gamma}            (P3-7)

    \\dot p = v_r - \\sigma_0 \\frac{|v_r|}{h(v_r)} p                         (P3-5)

    F_x = (\\sigma_0 p + \\sigma_1 \\dot p + \\sigma_2 v_r) F_z                (P3-4)

The quasi-static form (P3-8) is the steady state of the *distributed* model
(Canudas de Wit & Tsiotras 1999) over a contact patch of length ``L`` with a
uniform load, ``s`` the slip ratio and ``q = h / (sigma0 L |s|)``:

.. math::

    F_{QSL} = \\mathrm{sgn}(v_r) h F_z \\big[1 + (1 - \\sigma_1 |v_r| / h)\\,
              q\\,(e^{-1/q} - 1)\\big] + \\sigma_2 v_r F_z

It is the steady state of :func:`distributed_bristle_rate` (tested), and
tends to the lumped model's steady state ``sgn(v_r) h + sigma2 v_r`` as
``sigma0 L |s| / h -> inf``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from railobs.arrays import FloatArray
from railobs.contact.lugre_kernel import lumped_point


@dataclass(frozen=True)
class LuGreParams:
    """The LuGre parameters fitted to Polach (P3-14); ``mu_s``, ``mu_c`` come from the track."""

    sigma0_per_m: float
    """Bristle stiffness per unit load."""
    sigma1_s_per_m: float
    """Bristle damping per unit load."""
    sigma2_s_per_m: float
    """Viscous friction per unit load."""
    stribeck_velocity_mps: float
    """``v_s`` of (P3-7)."""
    stribeck_exponent: float
    """``gamma`` of (P3-7)."""
    contact_length_m: float
    """``L``, the contact patch length of the distributed form."""
    regularisation_velocity_mps: float
    """``v_eps``: every ``|vr|`` is taken as ``sqrt(vr^2 + v_eps^2)``.

    At exact stick the lumped model's field is not smooth (``|vr|``) and its
    Stribeck slope is infinite for ``gamma < 1``; a linearly implicit
    integrator then sticks where the true solution slides. With ``v_eps`` the
    bristle creeps at a rate ``sigma0 v_eps / h`` instead of holding a force
    above ``h`` when the friction level falls.
    """

    def kernel_constants(self) -> tuple[float, float, float, float, float, float]:
        """``sigma0, sigma1, sigma2, v_s, gamma, v_eps``: the compiled point's parameters."""
        return (
            self.sigma0_per_m,
            self.sigma1_s_per_m,
            self.sigma2_s_per_m,
            self.stribeck_velocity_mps,
            self.stribeck_exponent,
            self.regularisation_velocity_mps,
        )


def slip_magnitude_mps(relative_velocity_mps: ArrayLike, params: LuGreParams) -> FloatArray:
    """The regularised ``|vr| = sqrt(vr^2 + v_eps^2)``."""
    vr = np.asarray(relative_velocity_mps, dtype=float)
    return np.asarray(np.sqrt(vr * vr + params.regularisation_velocity_mps**2), dtype=float)


def stribeck(
    relative_velocity_mps: ArrayLike, mu_s: ArrayLike, mu_c: ArrayLike, params: LuGreParams
) -> FloatArray:
    """``h(vr)`` of (P3-7): from ``mu_s`` at zero slip down to ``mu_c`` at large slip."""
    magnitude = slip_magnitude_mps(relative_velocity_mps, params)
    mu_s_arr = np.asarray(mu_s, dtype=float)
    mu_c_arr = np.asarray(mu_c, dtype=float)
    decay = np.exp(-((magnitude / params.stribeck_velocity_mps) ** params.stribeck_exponent))
    return mu_c_arr + (mu_s_arr - mu_c_arr) * decay


def lumped_bristle_rate(
    relative_velocity_mps: ArrayLike, bristle_m: ArrayLike, h: ArrayLike, params: LuGreParams
) -> FloatArray:
    """``dp/dt`` of (P3-5)."""
    vr = np.asarray(relative_velocity_mps, dtype=float)
    magnitude = slip_magnitude_mps(vr, params)
    return vr - params.sigma0_per_m * magnitude / np.asarray(h, dtype=float) * np.asarray(
        bristle_m, dtype=float
    )


def lumped_force(
    relative_velocity_mps: ArrayLike,
    bristle_m: ArrayLike,
    bristle_rate_mps: ArrayLike,
    normal_force_n: ArrayLike,
    params: LuGreParams,
) -> FloatArray:
    """``Fx`` of (P3-4), in N, with the sign of the slip (force against the slip)."""
    return (
        params.sigma0_per_m * np.asarray(bristle_m, dtype=float)
        + params.sigma1_s_per_m * np.asarray(bristle_rate_mps, dtype=float)
        + params.sigma2_s_per_m * np.asarray(relative_velocity_mps, dtype=float)
    ) * np.asarray(normal_force_n, dtype=float)


@dataclass(frozen=True)
class LumpedContact:
    """The lumped model (P3-4, P3-5) at one contact state, per unit normal load, with the
    partial derivatives an analytic Jacobian needs (``|vr|`` regularised throughout)."""

    bristle_rate_mps: float
    adhesion: float
    """``Fx / Fz``: ``sigma0 p + sigma1 dp/dt + sigma2 vr``."""
    dpdot_dvr: float
    dpdot_dp: float
    dadhesion_dvr: float
    dadhesion_dp: float


def lumped_contact(
    relative_velocity_mps: float, bristle_m: float, mu_s: float, mu_c: float, params: LuGreParams
) -> LumpedContact:
    """The lumped model at ``(vr, p)`` under a friction from ``mu_s`` (stick) to ``mu_c``
    (:func:`railobs.contact.lugre_kernel.lumped_point`)."""
    return LumpedContact(
        *lumped_point(
            float(relative_velocity_mps), float(bristle_m), float(mu_s), float(mu_c),
            *params.kernel_constants(),
        )
    )  # fmt: skip


def quasi_static_force(
    relative_velocity_mps: ArrayLike,
    slip_ratio: ArrayLike,
    normal_force_n: ArrayLike,
    mu_s: ArrayLike,
    mu_c: ArrayLike,
    params: LuGreParams,
) -> FloatArray:
    """``Fx`` of the quasi-static distributed LuGre form (P3-8), in N.

    At ``s = 0`` the bracket's limit is 0 (``q -> inf``), so the force is the
    viscous term alone; the computation avoids the 0/0.
    """
    vr = np.asarray(relative_velocity_mps, dtype=float)
    s = np.abs(np.asarray(slip_ratio, dtype=float))
    h = stribeck(vr, mu_s, mu_c, params)
    patch = params.sigma0_per_m * params.contact_length_m * s  # = h / q
    inv_q = patch / h
    # q (e^{-1/q} - 1) = expm1(-x) / x with x = 1/q, which tends to -1 as x -> 0.
    tiny = 1e-12
    ratio = np.where(inv_q > tiny, np.expm1(-inv_q) / np.maximum(inv_q, tiny), -1.0)
    bracket = 1.0 + (1.0 - params.sigma1_s_per_m * np.abs(vr) / h) * ratio
    return (np.sign(vr) * h * bracket + params.sigma2_s_per_m * vr) * np.asarray(
        normal_force_n, dtype=float
    )


def distributed_bristle_rate(
    bristles_m: FloatArray,
    relative_velocity_mps: float,
    rolling_speed_mps: float,
    h: float,
    params: LuGreParams,
) -> FloatArray:
    """``dz_i/dt`` of the distributed LuGre model by the method of lines.

    .. math::

        \\partial_t z + |\\omega R| \\, \\partial_\\xi z = v_r - \\sigma_0 \\frac{|v_r|}{h} z,
        \\qquad z(\\xi = 0) = 0

    on ``N`` equal cells along the patch, first-order upwind in ``xi``.
    """
    n = bristles_m.shape[0]
    dxi = params.contact_length_m / n
    upstream = np.concatenate(([0.0], bristles_m[:-1]))
    transport = abs(rolling_speed_mps) * (bristles_m - upstream) / dxi
    local = (
        relative_velocity_mps - params.sigma0_per_m * abs(relative_velocity_mps) / h * bristles_m
    )
    return np.asarray(local - transport, dtype=float)


def distributed_force(
    bristles_m: FloatArray,
    relative_velocity_mps: float,
    h: float,
    normal_force_n: float,
    params: LuGreParams,
) -> float:
    """Mean patch force of the distributed model (uniform load), in N.

    The damping acts on the local bristle rate ``vr - sigma0 |vr| / h z``, the
    form whose steady state is (P3-8).
    """
    local_rate = (
        relative_velocity_mps - params.sigma0_per_m * abs(relative_velocity_mps) / h * bristles_m
    )
    stress = (
        params.sigma0_per_m * bristles_m
        + params.sigma1_s_per_m * local_rate
        + params.sigma2_s_per_m * relative_velocity_mps
    )
    return float(np.mean(stress) * normal_force_n)
