"""Paper 3's LMI synthesis: feasible, independently verified, exactly discretised."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm

from railobs.observers.robust_lmi import BUNDLED, load_estimator
from railobs.plants import load_plant
from railobs.synthesis import (
    SynthesisError,
    closed_loop,
    discretise,
    hinf_norm,
    synthesise,
    uncertain_model,
    verify,
)

PARAMS = load_plant("locomotive").params  # type: ignore[attr-defined]
MODEL = uncertain_model(PARAMS, rolling_resistance=0.002, delta_max=5.0)


def test_the_model_is_the_linearised_plant() -> None:
    """A(delta) x reproduces the plant's derivative where f(vr) = delta (sliding, constant h)."""
    x = np.array([20.0, 0.4, 0.05])  # omega, vr, sigma0 p
    delta = 2.0
    a = MODEL.a(delta)
    lugre = PARAMS.friction
    rate_p_tilde = lugre.sigma0_per_m * (x[1] - delta * x[2])  # sigma0 (vr - sigma0 f p)
    assert (a @ x)[2] == pytest.approx(rate_p_tilde)
    force_per_fz = (
        lugre.sigma0_per_m * (x[2] / lugre.sigma0_per_m)
        + (lugre.sigma1_s_per_m + lugre.sigma2_s_per_m) * x[1]
        - lugre.sigma1_s_per_m * delta * x[2]
    )
    j = PARAMS.wheel_inertia_kgm2()
    omega_rate = -PARAMS.wheel_radius_m * force_per_fz * PARAMS.axle_load_n() / j
    assert (a @ x)[0] == pytest.approx(omega_rate, rel=1e-9)


def test_hinf_norm_of_a_first_order_lag() -> None:
    """|1 / (s + 2)| peaks at 1/2 at s = 0."""
    assert hinf_norm(np.array([[-2.0]]), np.array([[1.0]]), np.array([[1.0]])) == pytest.approx(
        0.5, rel=1e-5
    )


def test_hinf_norm_of_a_resonance_matches_the_frequency_response() -> None:
    a = np.array([[0.0, 1.0], [-100.0, -0.4]])
    b, c = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    peak = max(
        abs((c @ np.linalg.solve(1j * w * np.eye(2) - a, b))[0, 0])
        for w in np.linspace(9.9, 10.1, 20001)
    )
    assert hinf_norm(a, b, c) == pytest.approx(peak, rel=1e-4)


def test_synthesis_is_verified_on_the_grid_and_the_vertices() -> None:
    estimator = synthesise(MODEL)
    check = verify(MODEL, estimator, points=201)
    assert check.stable and check.passed
    assert 0 < check.worst_gain <= estimator.gamma * (1 + 1e-6)


def test_verification_catches_a_wrong_estimator() -> None:
    estimator = synthesise(MODEL)
    broken = replace(estimator, a_e=estimator.a_e + 1e3 * np.eye(3))  # unstable
    assert not verify(MODEL, broken, points=11).passed
    lying = replace(estimator, gamma=estimator.gamma * 1e-3)
    assert not verify(MODEL, lying, points=11).passed


def test_an_infeasible_problem_says_so() -> None:
    """An unstable slip mode that the wheel speed cannot see: no estimator bounds the error."""
    hidden = replace(
        MODEL,
        a0=np.diag([-1.0, 1.0, -1.0]),
        a1=np.zeros((3, 3)),
        b=np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 0.0]]),
    )
    with pytest.raises(SynthesisError, match="LMI synthesis failed"):
        synthesise(hidden)


def test_exact_discretisation() -> None:
    estimator, _ = load_estimator(BUNDLED)
    phi, g_y, _ = discretise(estimator, 0.002)
    np.testing.assert_allclose(phi, expm(estimator.a_e * 0.002), rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(np.linalg.eigvals(phi))) < 1.0  # stable at the service rate
    # a constant input: Phi x + G u converges to -A^-1 B u
    steady = np.linalg.solve(np.eye(3) - phi, g_y[:, 0])
    np.testing.assert_allclose(
        steady, -np.linalg.solve(estimator.a_e, estimator.b_ey[:, 0]), rtol=1e-6
    )


def test_the_bundled_estimator_is_still_verified() -> None:
    estimator, _ = load_estimator(BUNDLED)
    bundled_range = replace(MODEL, delta_max=50.0)
    assert verify(bundled_range, estimator, points=201).passed
    a_cl, _, _ = closed_loop(bundled_range, estimator, 25.0)
    assert np.max(np.linalg.eigvals(a_cl).real) < 0


def test_an_estimator_file_of_another_order_is_refused_by_name(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The observer steps three states written out: a file with four is a config error that
    says so, not an estimator read with its fourth state left out."""
    from railobs.config import ConfigError

    text = BUNDLED.read_text(encoding="utf-8")
    estimator, _ = load_estimator(BUNDLED)
    four = np.zeros((4, 4))
    four[:3, :3] = estimator.a_e
    wrong = tmp_path / "four_states.toml"
    wrong.write_text(
        text.replace(f"a_e = {estimator.a_e.tolist()}", f"a_e = {four.tolist()}"),
        encoding="utf-8",
    )
    assert wrong.read_text(encoding="utf-8") != text
    with pytest.raises(ConfigError, match="three states"):
        load_estimator(wrong)
