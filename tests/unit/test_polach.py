"""Polach's law: the physical invariants of docs/model.md sec. 1 on every parameter set."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from railobs.contact.polach import (
    POLACH_2005_DRY,
    POLACH_2005_WET,
    PolachParams,
    creep_force,
    creep_force_with_partials,
    friction_coefficient,
    full_scale_coefficients,
)
from railobs.contact.polach_kernel import contact_point
from railobs.plants import load_plant

RIG = load_plant("running-gear").params.contact  # type: ignore[attr-defined]
FULL = load_plant("braked-wheelset").params.contact  # type: ignore[attr-defined]
PARAMETER_SETS = {
    "rig": (RIG, 85.0),
    "full-scale dry": (FULL.at(POLACH_2005_DRY.mu0), 39240.0),
    "full-scale wet": (FULL.at(POLACH_2005_WET.mu0), 39240.0),
}
slip = st.floats(-5.0, 5.0, allow_nan=False)
speed = st.floats(-60.0, 60.0, allow_nan=False)
mu0 = st.floats(0.05, 0.6)


@pytest.mark.parametrize("name", PARAMETER_SETS)
@settings(max_examples=200, deadline=None)
@given(w=slip, v=speed, mu=mu0)
def test_contact_only_dissipates_and_stays_below_coulomb(
    name: str, w: float, v: float, mu: float
) -> None:
    params, fz = PARAMETER_SETS[name]
    fx = float(creep_force(w, v, fz, mu, params))
    assert math.isfinite(fx)
    assert fx * w >= 0.0
    assert abs(fx) <= float(friction_coefficient(w, mu, params)) * fz * (1 + 1e-12)


@pytest.mark.parametrize("name", PARAMETER_SETS)
@settings(max_examples=100, deadline=None)
@given(w=slip, v=speed, mu=mu0)
def test_odd_in_slip(name: str, w: float, v: float, mu: float) -> None:
    params, fz = PARAMETER_SETS[name]
    assert float(creep_force(-w, v, fz, mu, params)) == pytest.approx(
        -float(creep_force(w, v, fz, mu, params)), abs=1e-12
    )


@pytest.mark.parametrize("name", PARAMETER_SETS)
def test_zero_at_zero_slip_and_monotone_for_small_slip(name: str) -> None:
    params, fz = PARAMETER_SETS[name]
    assert float(creep_force(0.0, 3.0, fz, 0.3, params)) == 0.0
    w = np.linspace(-1e-3, 1e-3, 201)
    assert np.all(np.diff(creep_force(w, 3.0, fz, 0.3, params)) > 0)


@pytest.mark.parametrize("name", PARAMETER_SETS)
def test_finite_and_continuous_through_standstill(name: str) -> None:
    params, fz = PARAMETER_SETS[name]
    v = np.linspace(-0.01, 0.01, 2001)
    fx = creep_force(0.002, v, fz, 0.3, params)
    assert np.all(np.isfinite(fx))
    assert np.max(np.abs(np.diff(fx))) < 1e-3 * fz


def test_bracket_has_ka_eps_squared_not_ka_times_eps_squared() -> None:
    """(P1-6) by hand at one point: the denominator is 1 + (kA eps)^2."""
    params, fz = RIG, 85.0
    w, v, mu_0 = 0.01, 2.0, 0.3
    mu = mu_0 * (
        (1 - params.friction_ratio_A) * math.exp(-params.friction_decay_B_s_per_m * w)
        + params.friction_ratio_A
    )
    ka, ks = params.reduction_adhesion_kA, params.reduction_slip_kS
    v_reg = math.hypot(v, params.min_reference_speed_mps)
    eps = (80.8e9 * math.pi * 1e-7 * 4.346 / (4 * fz * mu)) * (ka + ks) / 2 * (w / v_reg)
    expected = 2 * fz * mu / math.pi * (ka * eps / (1 + (ka * eps) ** 2) + math.atan(ks * eps))
    assert float(creep_force(w, v, fz, mu_0, params)) == pytest.approx(expected, rel=1e-12)


def test_rig_operating_point_of_paper1() -> None:
    """With Fz = 85 N and mu0 = 0.3 the wheels can carry ~25 N, enough for the 23 N of Fig. 3."""
    w = np.linspace(0.0, 0.3, 3001)
    fx = creep_force(w, 3.0, 85.0, 0.3, RIG)
    assert 24.0 < fx.max() < 25.5
    assert 16.0 < creep_force(w, 3.0, 85.0, 0.2, RIG).max() < 17.2


@pytest.mark.parametrize("name", PARAMETER_SETS)
@pytest.mark.parametrize(("w", "v"), [(0.003, 1.0), (-0.2, 4.0), (0.05, 0.02), (1.5, 30.0)])
def test_partials_match_finite_differences(name: str, w: float, v: float) -> None:
    params, fz = PARAMETER_SETS[name]
    mu = 0.25
    got = creep_force_with_partials(w, v, fz, mu, params)
    h = 1e-7

    def central(f: float, df_args: tuple[float, float, float]) -> float:
        return float(
            (
                creep_force(w + df_args[0], v + df_args[1], fz, mu + df_args[2], params)
                - creep_force(w - df_args[0], v - df_args[1], fz, mu - df_args[2], params)
            )
            / (2 * f)
        )

    assert float(got.d_slip_velocity) == pytest.approx(central(h, (h, 0, 0)), rel=1e-5)
    assert float(got.d_reference_speed) == pytest.approx(central(h, (0, h, 0)), rel=1e-5, abs=1e-6)
    assert float(got.d_mu0) == pytest.approx(central(h, (0, 0, h)), rel=1e-5)


def test_vectorised_over_wheels_equals_wheel_by_wheel() -> None:
    w = np.array([0.01, -0.02, 0.3, 0.0])
    mu = np.array([0.3, 0.2, 0.25, 0.3])
    together = creep_force(w, 2.0, 85.0, mu, RIG)
    alone = [float(creep_force(wi, 2.0, 85.0, mi, RIG)) for wi, mi in zip(w, mu, strict=True)]
    np.testing.assert_allclose(together, alone, rtol=1e-14)


def test_full_scale_sets_interpolate_between_wet_and_dry() -> None:
    assert full_scale_coefficients(0.55) == POLACH_2005_DRY
    assert full_scale_coefficients(0.30) == POLACH_2005_WET
    mid = full_scale_coefficients(0.425)
    assert mid.friction_decay_B_s_per_m == pytest.approx(0.40)
    assert mid.reduction_adhesion_kA == pytest.approx(0.65)
    low = full_scale_coefficients(0.09)
    assert (low.mu0, low.reduction_slip_kS) == (0.09, POLACH_2005_WET.reduction_slip_kS)


def test_paper1_form_carries_the_mean_reduction_factor() -> None:
    from dataclasses import replace

    from railobs.contact.polach import GradientForm

    polach = replace(RIG, gradient_form=GradientForm.POLACH2005)
    factor = (RIG.reduction_adhesion_kA + RIG.reduction_slip_kS) / 2
    assert RIG.gradient_factor_n == pytest.approx(factor * polach.gradient_factor_n)
    assert isinstance(RIG, PolachParams)


@pytest.mark.parametrize("name", PARAMETER_SETS)
@settings(max_examples=100, deadline=None)
@given(w=slip, v=speed, mu=mu0)
def test_the_compiled_point_form_is_the_vectorised_law(
    name: str, w: float, v: float, mu: float
) -> None:
    params, fz = PARAMETER_SETS[name]
    vectorised = creep_force_with_partials(w, v, fz, mu, params)
    compiled = contact_point(w, v, fz, mu, params.point_constants)
    assert compiled == pytest.approx([float(value) for value in vectorised], rel=1e-12, abs=1e-9)
