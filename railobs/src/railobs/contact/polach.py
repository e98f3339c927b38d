"""Polach's wheel-rail creep-force law, vectorised over wheels.

Sign convention (forward positive): the slip velocity is ``w = r_W omega - v``
(wheel circumference faster than the rail or roller surface is positive) and
``Fx`` is the force the rail exerts *against* the slip, so ``Fx`` has the sign
of ``w`` and the contact dissipates the power ``Fx * w >= 0``.

.. math::

    \\mu(w) = \\mu_0 \\big((1 - A) e^{-B |w|} + A\\big)                     (P1-4)

    s = w / v                                                             (P1-8)

    \\varepsilon = K_\\varepsilon \\, s / \\mu                              (P1-7)

    F_x = \\frac{2 F_z \\mu}{\\pi} \\Big( \\frac{k_A \\varepsilon}{1 + (k_A \\varepsilon)^2}
          + \\arctan(k_S \\varepsilon) \\Big)                               (P1-6)

The gradient factor ``K_eps`` has two published forms (see
:class:`GradientForm`): paper 1 (Schwarz & Keck 2019, eq. 7) multiplies by
``(kA + kS) / 2``; Polach 2005 (Wear 258) does not.

At standstill ``s = w / v`` is singular. The reference speed is regularised
smoothly, ``v_reg = sqrt(v^2 + v_min^2)``, so ``Fx`` stays finite and
continuously differentiable through ``v = 0``.
"""

from __future__ import annotations

import enum
import functools
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from railobs.arrays import FloatArray
from railobs.config import bounds


class GradientForm(enum.Enum):
    """Which published form of the tangential stress gradient (P1-7) to use."""

    PAPER1 = "paper1"
    """``eps = G pi a b c11 (kA + kS)/2 / (4 Fz mu) * s``: plant A's Table 1 values."""
    POLACH2005 = "polach2005"
    """``eps = G pi a b c11 / (4 Fz mu) * s``: Polach's full-scale parameter sets."""


@dataclass(frozen=True)
class PolachParams:
    """Contact parameters of Polach's law except the track's static friction ``mu0``.

    ``mu0`` is an input (it varies with the track condition over time), not a
    parameter.
    """

    friction_ratio_A: float = field(metadata=bounds(gt=0, le=1))
    """``A = mu_inf / mu0``: friction left at infinite slip velocity, as a fraction."""
    friction_decay_B_s_per_m: float = field(metadata=bounds(ge=0))
    """``B``: exponential decrease of friction with slip velocity."""
    reduction_adhesion_kA: float = field(metadata=bounds(gt=0, le=1))
    """``kA``: reduction factor in the area of adhesion."""
    reduction_slip_kS: float = field(metadata=bounds(gt=0, le=1))
    """``kS``: reduction factor in the area of slip."""
    kalker_c11: float = field(metadata=bounds(gt=0))
    """Kalker's longitudinal creep coefficient."""
    contact_semi_axes_product_m2: float = field(metadata=bounds(gt=0))
    """``a * b``, the product of the contact ellipse's semi-axes."""
    shear_modulus_pa: float = field(metadata=bounds(gt=0))
    """``G``, the combined shear modulus of wheel and rail."""
    gradient_form: GradientForm
    """Which form of (P1-7) these values belong to."""
    min_reference_speed_mps: float = field(default=0.05, metadata=bounds(gt=0))
    """``v_min`` of the standstill regularisation."""

    @functools.cached_property
    def gradient_factor_n(self) -> float:
        """``K_eps * Fz``: the load-independent part of (P1-7), in newtons."""
        base = _gradient_base_n(
            self.shear_modulus_pa, self.contact_semi_axes_product_m2, self.kalker_c11
        )
        if self.gradient_form is GradientForm.PAPER1:
            return float(base * (self.reduction_adhesion_kA + self.reduction_slip_kS) / 2.0)
        return float(base)

    @functools.cached_property
    def point_constants(self) -> tuple[float, float, float, float, float, float]:
        """``(A, B, kA, kS, K_eps Fz, v_min^2)``: what :func:`creep_force_point` needs."""
        return (
            self.friction_ratio_A,
            self.friction_decay_B_s_per_m,
            self.reduction_adhesion_kA,
            self.reduction_slip_kS,
            self.gradient_factor_n,
            self.min_reference_speed_mps**2,
        )


def _gradient_base_n(shear_modulus_pa: float, semi_axes_m2: float, kalker_c11: float) -> float:
    """``G pi a b c11 / 4``: (P1-7)'s load-independent part in both forms, N."""
    return float(shear_modulus_pa * np.pi * semi_axes_m2 * kalker_c11 / 4.0)


class CreepForce(NamedTuple):
    """Creep force and its partial derivatives, each shaped like the inputs."""

    force_n: FloatArray
    d_slip_velocity: FloatArray
    """``dFx/dw`` in N/(m/s)."""
    d_reference_speed: FloatArray
    """``dFx/dv`` in N/(m/s)."""
    d_mu0: FloatArray
    """``dFx/dmu0`` in N."""


def friction_coefficient(
    slip_velocity_mps: ArrayLike, mu0: ArrayLike, params: PolachParams
) -> FloatArray:
    """``mu(w)`` of (P1-4): the friction coefficient falling with slip velocity."""
    w = np.asarray(slip_velocity_mps, dtype=float)
    A = params.friction_ratio_A
    decay = np.exp(-params.friction_decay_B_s_per_m * np.abs(w))
    return np.asarray(np.asarray(mu0, dtype=float) * ((1.0 - A) * decay + A), dtype=float)


def _bracket(eps: FloatArray, kA: float, kS: float) -> FloatArray:
    """The bracket ``g(eps)`` of (P1-6)."""
    kae = kA * eps
    return np.asarray(kae / (1.0 + kae * kae) + np.arctan(kS * eps), dtype=float)


class _Contact(NamedTuple):
    """The intermediate quantities of (P1-4..8) at one operating point."""

    w: FloatArray
    v: FloatArray
    fz: FloatArray
    mu0: FloatArray
    decay: FloatArray
    mu: FloatArray
    v_reg: FloatArray
    gain: FloatArray
    eps: FloatArray


def _contact(
    slip_velocity_mps: ArrayLike,
    reference_speed_mps: ArrayLike,
    normal_force_n: ArrayLike,
    mu0: ArrayLike,
    params: PolachParams,
) -> _Contact:
    w = np.asarray(slip_velocity_mps, dtype=float)
    v = np.asarray(reference_speed_mps, dtype=float)
    fz = np.asarray(normal_force_n, dtype=float)
    mu0_arr = np.asarray(mu0, dtype=float)
    A = params.friction_ratio_A
    decay = np.exp(-params.friction_decay_B_s_per_m * np.abs(w))
    mu = mu0_arr * ((1.0 - A) * decay + A)
    v_reg = np.sqrt(v * v + params.min_reference_speed_mps**2)
    gain = params.gradient_factor_n / fz  # K_eps
    eps = gain * w / (v_reg * mu)
    return _Contact(w, v, fz, mu0_arr, decay, mu, v_reg, gain, eps)


def creep_force(
    slip_velocity_mps: ArrayLike,
    reference_speed_mps: ArrayLike,
    normal_force_n: ArrayLike,
    mu0: ArrayLike,
    params: PolachParams,
) -> FloatArray:
    """Longitudinal creep force ``Fx`` (N) of (P1-6); broadcasts over wheels."""
    c = _contact(slip_velocity_mps, reference_speed_mps, normal_force_n, mu0, params)
    g = _bracket(c.eps, params.reduction_adhesion_kA, params.reduction_slip_kS)
    return np.asarray(2.0 * c.fz / np.pi * c.mu * g, dtype=float)


def creep_force_with_partials(
    slip_velocity_mps: ArrayLike,
    reference_speed_mps: ArrayLike,
    normal_force_n: ArrayLike,
    mu0: ArrayLike,
    params: PolachParams,
) -> CreepForce:
    """``Fx`` of (P1-6) with its analytic partials in ``w``, ``v`` and ``mu0``.

    With ``g(eps)`` the bracket of (P1-6), ``mu' = dmu/dw`` and
    ``v_reg = sqrt(v^2 + v_min^2)``:

    .. math::

        \\partial_w F_x = \\tfrac{2 F_z}{\\pi}\\big(\\mu' g + \\mu g'
            (\\tfrac{K}{v_{reg}\\mu} - \\tfrac{\\varepsilon \\mu'}{\\mu})\\big)

        \\partial_v F_x = -\\tfrac{2 F_z \\mu}{\\pi} g' \\varepsilon \\, v / v_{reg}^2

        \\partial_{\\mu_0} F_x = \\tfrac{2 F_z \\mu}{\\pi \\mu_0} (g - \\varepsilon g')

    (``mu0``'s partial holds ``A, B, kA, kS`` fixed.)
    """
    c = _contact(slip_velocity_mps, reference_speed_mps, normal_force_n, mu0, params)
    kA, kS = params.reduction_adhesion_kA, params.reduction_slip_kS
    kae2 = (kA * c.eps) ** 2
    kse = kS * c.eps
    g = kA * c.eps / (1.0 + kae2) + np.arctan(kse)
    dg = kA * (1.0 - kae2) / (1.0 + kae2) ** 2 + kS / (1.0 + kse * kse)
    A, B = params.friction_ratio_A, params.friction_decay_B_s_per_m
    dmu_dw = (-(1.0 - A) * B) * c.mu0 * np.sign(c.w) * c.decay
    scale_mu = (2.0 / np.pi) * c.fz * c.mu
    d_eps_dw = c.gain / (c.v_reg * c.mu) - c.eps * dmu_dw / c.mu
    return CreepForce(
        force_n=scale_mu * g,
        d_slip_velocity=(2.0 / np.pi) * c.fz * dmu_dw * g + scale_mu * dg * d_eps_dw,
        d_reference_speed=-scale_mu * dg * c.eps * c.v / (c.v_reg * c.v_reg),
        d_mu0=scale_mu / c.mu0 * (g - c.eps * dg),
    )


def creep_force_point(
    slip_velocity_mps: float,
    reference_speed_mps: float,
    normal_force_n: float,
    mu0: float,
    constants: tuple[float, float, float, float, float, float],
) -> tuple[float, float, float, float]:
    """:func:`creep_force_with_partials` for one contact, on plain floats.

    ``constants`` is :attr:`PolachParams.point_constants`. Returns ``(Fx, dFx/dw,
    dFx/dv, dFx/dmu0)``. The fixed-rate paths (the observers' step, the
    simulator's step) evaluate four wheels at a time, where NumPy's per-call
    overhead dominates; they run this compiled by Numba (written so that it
    compiles: floats and ``math`` only). A test pins it to the vectorised form.
    """
    w, v = slip_velocity_mps, reference_speed_mps
    A, B, kA, kS, gradient_factor_n, v_min2 = constants
    decay = math.exp(-B * abs(w))
    mu = mu0 * ((1.0 - A) * decay + A)
    v_reg2 = v * v + v_min2
    v_reg = math.sqrt(v_reg2)
    gain = gradient_factor_n / normal_force_n
    eps = gain * w / (v_reg * mu)
    kae2 = (kA * eps) ** 2
    kse = kS * eps
    g = kA * eps / (1.0 + kae2) + math.atan(kse)
    dg = kA * (1.0 - kae2) / (1.0 + kae2) ** 2 + kS / (1.0 + kse * kse)
    dmu_dw = -(1.0 - A) * B * mu0 * math.copysign(decay, w) if w != 0.0 else 0.0
    scale_mu = (2.0 / math.pi) * normal_force_n * mu
    d_eps_dw = gain / (v_reg * mu) - eps * dmu_dw / mu
    return (
        scale_mu * g,
        (2.0 / math.pi) * normal_force_n * dmu_dw * g + scale_mu * dg * d_eps_dw,
        -scale_mu * dg * eps * v / v_reg2,
        scale_mu / mu0 * (g - eps * dg),
    )


@dataclass(frozen=True)
class FullScaleCondition:
    """One of Polach's full-scale track conditions (Polach 2005, Table 2)."""

    mu0: float
    friction_ratio_A: float = field(metadata=bounds(gt=0, le=1))
    friction_decay_B_s_per_m: float
    reduction_adhesion_kA: float
    reduction_slip_kS: float


POLACH_2005_DRY = FullScaleCondition(0.55, 0.40, 0.60, 1.00, 0.40)
POLACH_2005_WET = FullScaleCondition(0.30, 0.40, 0.20, 0.30, 0.10)


@functools.lru_cache(maxsize=4096)  # the simulator asks it of each contact at every stage
def full_scale_coefficients(mu0: float) -> FullScaleCondition:
    """Polach's coefficients for a track of static friction ``mu0``.

    ``A, B, kA, kS`` are interpolated linearly between the wet (``mu0 = 0.30``)
    and dry (``mu0 = 0.55``) sets by where ``mu0`` lies between them, and held
    at the nearer set outside that range (a lower ``mu0``, e.g. leaves, keeps
    the wet shape at its own level).
    """
    return FullScaleCondition(mu0, *_full_scale_blend(mu0))


def _full_scale_blend(mu0: float) -> tuple[float, float, float, float]:
    """``(A, B, kA, kS)`` of :func:`full_scale_coefficients`."""
    wet, dry = POLACH_2005_WET, POLACH_2005_DRY
    share = min(max((mu0 - wet.mu0) / (dry.mu0 - wet.mu0), 0.0), 1.0)

    def blend(wet_value: float, dry_value: float) -> float:
        return wet_value + share * (dry_value - wet_value)

    return (
        blend(wet.friction_ratio_A, dry.friction_ratio_A),
        blend(wet.friction_decay_B_s_per_m, dry.friction_decay_B_s_per_m),
        blend(wet.reduction_adhesion_kA, dry.reduction_adhesion_kA),
        blend(wet.reduction_slip_kS, dry.reduction_slip_kS),
    )


@dataclass(frozen=True)
class FullScaleContact:
    """A full-scale wheel-rail contact whose coefficients follow the track condition.

    Only the geometry and material are fixed; ``A, B, kA, kS`` come from
    :func:`full_scale_coefficients` for the track's ``mu0`` at each instant,
    and the gradient takes Polach's 2005 form.
    """

    kalker_c11: float = field(metadata=bounds(gt=0))
    contact_semi_axes_product_m2: float = field(metadata=bounds(gt=0))
    shear_modulus_pa: float = field(metadata=bounds(gt=0))
    min_reference_speed_mps: float = field(default=0.05, metadata=bounds(gt=0))

    @functools.lru_cache(maxsize=64)  # noqa: B019 - frozen and hashable; a track has few levels
    def at(self, mu0: float) -> PolachParams:
        """Polach's parameters on a track of static friction ``mu0``."""
        condition = full_scale_coefficients(mu0)
        return PolachParams(
            friction_ratio_A=condition.friction_ratio_A,
            friction_decay_B_s_per_m=condition.friction_decay_B_s_per_m,
            reduction_adhesion_kA=condition.reduction_adhesion_kA,
            reduction_slip_kS=condition.reduction_slip_kS,
            kalker_c11=self.kalker_c11,
            contact_semi_axes_product_m2=self.contact_semi_axes_product_m2,
            shear_modulus_pa=self.shear_modulus_pa,
            gradient_form=GradientForm.POLACH2005,
            min_reference_speed_mps=self.min_reference_speed_mps,
        )

    def point_constants_at(self, mu0: float) -> tuple[float, float, float, float, float, float]:
        """``at(mu0).point_constants`` without building :meth:`at`'s parameters: an
        observer's friction is new at every step, and a miss of that cache cost more than
        the force."""
        return (
            *_full_scale_blend(mu0),
            self._gradient_factor_n,
            self.min_reference_speed_mps**2,
        )

    @functools.cached_property
    def _gradient_factor_n(self) -> float:
        """:attr:`PolachParams.gradient_factor_n` of (P1-7) in Polach's 2005 form, which
        :meth:`at` gives."""
        return _gradient_base_n(
            self.shear_modulus_pa, self.contact_semi_axes_product_m2, self.kalker_c11
        )
