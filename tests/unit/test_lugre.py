"""LuGre: the quasi-static form is the distributed steady state, shaped as paper 3's Fig. 2."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.sparse import diags

from railobs.contact.lugre import (
    distributed_bristle_rate,
    distributed_force,
    lumped_bristle_rate,
    lumped_force,
    quasi_static_force,
    stribeck,
)
from railobs.plants import load_plant

FITTED = load_plant("locomotive").params.friction  # type: ignore[attr-defined]
TYRE = replace(
    FITTED,
    sigma0_per_m=40.0,
    sigma1_s_per_m=4.95,
    sigma2_s_per_m=0.0018,
    stribeck_velocity_mps=12.5,
    stribeck_exponent=0.5,
    contact_length_m=0.25,
)
MU_S, MU_C, FZ = 0.9, 0.5, 1000.0


@pytest.mark.parametrize(("v_vehicle", "slip_ratio"), [(10.0, 0.01), (10.0, 0.05), (20.0, 0.2)])
def test_quasi_static_form_is_the_distributed_steady_state(
    v_vehicle: float, slip_ratio: float
) -> None:
    vr = slip_ratio * v_vehicle
    rolling = v_vehicle  # |omega R| with s = vr / v, as in the fit
    h = float(stribeck(vr, MU_S, MU_C, TYRE))
    cells = 2000

    def rate(_t: float, z: np.ndarray) -> np.ndarray:
        return distributed_bristle_rate(z, vr, rolling, h, TYRE)

    upwind = diags(
        [np.ones(cells), np.ones(cells - 1)], [0, -1]
    )  # each cell sees only its upstream
    settle = solve_ivp(
        rate, (0, 0.5), np.zeros(cells), method="BDF", jac_sparsity=upwind, rtol=1e-8, atol=1e-12
    )
    dynamic = distributed_force(settle.y[:, -1], vr, h, FZ, TYRE)
    static = float(quasi_static_force(vr, slip_ratio, FZ, MU_S, MU_C, TYRE))
    assert dynamic == pytest.approx(static, rel=5e-3)


def test_lumped_steady_state_is_the_large_patch_limit() -> None:
    vr = 0.4
    h = float(stribeck(vr, MU_S, MU_C, TYRE))
    p_steady = h / TYRE.sigma0_per_m * np.sign(vr)  # dp/dt = 0 (regularisation aside)
    assert float(lumped_bristle_rate(vr, p_steady, h, TYRE)) == pytest.approx(0.0, abs=1e-5)
    lumped = float(lumped_force(vr, p_steady, 0.0, FZ, TYRE))
    long_patch = replace(TYRE, contact_length_m=1e4)
    assert float(quasi_static_force(vr, 0.05, FZ, MU_S, MU_C, long_patch)) == pytest.approx(
        lumped, rel=1e-3
    )


def test_quasi_static_form_is_odd_and_finite_at_zero_slip() -> None:
    assert float(quasi_static_force(0.0, 0.0, FZ, MU_S, MU_C, TYRE)) == 0.0
    for vr, s in [(0.3, 0.03), (2.0, 0.2)]:
        assert float(quasi_static_force(-vr, -s, FZ, MU_S, MU_C, TYRE)) == pytest.approx(
            -float(quasi_static_force(vr, s, FZ, MU_S, MU_C, TYRE))
        )


def test_shape_of_paper3_fig2() -> None:
    """With the parameters fitted to Polach, adhesion rises steeply with slip ratio to a peak,
    then falls slowly, and falls with speed. (The tyre literature's sigma1 = 4.95 s/m makes
    (1 - sigma1 |vr| / h) strongly negative at rail slip velocities: no such shape.)"""
    s = np.geomspace(1e-4, 0.5, 400)
    peaks = []
    for v in (5.0, 15.0, 25.0):
        mu = quasi_static_force(s * v, s, 1.0, 0.4, 0.16, FITTED)
        peak = int(np.argmax(mu))
        assert 0 < peak < len(s) - 1
        assert mu[peak // 4] < 0.9 * mu[peak]  # steep rise
        assert mu[-1] < mu[peak]  # slow fall after the peak
        peaks.append(mu[peak])
    assert peaks[0] > peaks[1] > peaks[2]


def test_friction_power_of_the_quasi_static_form_is_not_negative() -> None:
    vr = np.linspace(-3, 3, 301)
    force = quasi_static_force(vr, vr / 20.0, FZ, 0.3, 0.12, FITTED)
    assert np.all(force * vr >= 0)
