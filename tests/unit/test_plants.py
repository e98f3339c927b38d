"""The plants: analytic Jacobians, energy and the contact law's invariants on each."""

import numpy as np
import pytest

from railobs.plants import PLANTS, load_plant
from railobs.plants.braked_wheelset import brake_torque_nm
from railobs.plants.running_gear import kinetic_energy_j, mu0_jacobian

MU0 = 0.3


def _states(name: str) -> list[np.ndarray]:
    """States of each plant: rolling, slipping, sliding and near standstill."""
    plant = load_plant(name)
    states = []
    for speed, wheel_factor in [(5.0, 1.0), (5.0, 1.03), (20.0, 0.97), (0.02, 1.5), (0.3, 0.0)]:
        x = plant.initial_state(speed).copy()
        x[0] *= wheel_factor
        states.append(x)
    return states


def _inputs(name: str) -> np.ndarray:
    return {
        "running-gear": np.full(4, 2.0),
        "braked-wheelset": np.array([-1000.0, 2.0]),
        "locomotive": np.array([-3000.0]),
        "four-axle": np.array([-3000.0, -2000.0, 3000.0, 5000.0]),
    }[name]


@pytest.mark.parametrize("name", PLANTS)
def test_jacobian_matches_finite_differences(name: str) -> None:
    plant = load_plant(name)
    u = _inputs(name)
    mu0 = np.full(len(plant.contact_names), MU0)
    bristles = [i for i, state in enumerate(plant.state_names) if state.startswith("bristle")]
    for x in _states(name):
        x[bristles] = 1e-6
        rate, jac = plant.linearise(x, u, mu0)
        np.testing.assert_allclose(rate, plant.derivative(x, u, mu0), rtol=1e-13)
        numeric = np.empty_like(jac)
        for i in range(x.size):
            step = 1e-10 if i in bristles else 1e-7 * max(1.0, abs(x[i]))
            e = np.zeros(x.size)
            e[i] = step
            numeric[:, i] = (plant.derivative(x + e, u, mu0) - plant.derivative(x - e, u, mu0)) / (
                2 * step
            )
        # Central differences on a stiff field are good to ~1e-5 here, not better.
        np.testing.assert_allclose(jac, numeric, rtol=1e-4, atol=1e-6 * np.abs(numeric).max())


@pytest.mark.parametrize("name", ["running-gear", "braked-wheelset"])
def test_polach_plants_dissipate_and_respect_coulomb(name: str) -> None:
    plant = load_plant(name)
    mu0 = np.full(len(plant.contact_names), MU0)
    for x in _states(name):
        slip = plant.wheel_speed_mps(x) - plant.reference_speed_mps(x)
        fx = plant.creep_force_n(x, mu0)
        assert np.all(fx * slip >= 0)
        assert np.all(np.abs(fx) <= MU0 * plant.normal_force_n(x, mu0) * (1 + 1e-12))


@pytest.mark.parametrize("name", PLANTS)
def test_finite_and_continuous_through_standstill(name: str) -> None:
    """The reference speed passes through zero at a fixed small slip: no jump, no NaN."""
    plant = load_plant(name)
    wheel_radius = plant.params.wheel_radius_m  # type: ignore[attr-defined]
    u = _inputs(name)
    mu0 = np.full(len(plant.contact_names), MU0)
    rates = []
    for speed in np.linspace(-0.01, 0.01, 401):
        x = plant.initial_state(float(speed)).copy()
        x[list(plant.channels.wheel_states)] += 0.001 / wheel_radius
        rates.append(plant.derivative(x, u, mu0))
    rates_arr = np.array(rates)
    assert np.all(np.isfinite(rates_arr))
    assert np.max(np.abs(np.diff(rates_arr, axis=0))) < 0.02 * np.max(np.abs(rates_arr))


def test_running_gear_energy_balance() -> None:
    """dE/dt = sum(tau omega) - sum(Fx w): the contact only ever takes energy out."""
    plant = load_plant("running-gear")
    params = plant.params  # type: ignore[attr-defined]
    u = np.array([2.6, 2.0, -1.0, 0.0])
    mu0 = np.full(4, MU0)
    for x in _states("running-gear"):
        h = 1e-7
        rate = plant.derivative(x, u, mu0)
        energy_rate = (
            kinetic_energy_j(x + h * rate, params) - kinetic_energy_j(x - h * rate, params)
        ) / (2 * h)
        slip = plant.wheel_speed_mps(x) - plant.reference_speed_mps(x)
        dissipation = float(np.sum(plant.creep_force_n(x, mu0) * slip))
        assert dissipation >= 0
        assert energy_rate == pytest.approx(
            float(np.sum(u * x[:4])) - dissipation, rel=1e-5, abs=1e-6
        )


def test_running_gear_friction_sensitivity() -> None:
    """A wheel's friction moves only that wheel and the roller."""
    plant = load_plant("running-gear")
    x = _states("running-gear")[1]
    jac = mu0_jacobian(x, np.full(4, MU0), plant.params)  # type: ignore[attr-defined]
    assert jac[0, 0] < 0 < jac[4, 0]
    assert np.all(jac[1:4, 0] == 0)


def test_brake_torque_opposes_rotation_and_holds_at_standstill() -> None:
    params = load_plant("braked-wheelset").params  # type: ignore[attr-defined]
    assert brake_torque_nm(50.0, 3.8, params) > 0 > brake_torque_nm(-50.0, 3.8, params)
    assert brake_torque_nm(0.0, 3.8, params) == 0.0
    assert brake_torque_nm(50.0, 0.0, params) == 0.0
    slow = brake_torque_nm(1.0, 3.8, params) / 3.8
    fast = brake_torque_nm(60.0, 3.8, params) / 3.8
    assert slow > fast  # pad friction rises towards standstill


def test_the_pads_true_correction_is_their_rise_the_observers_are_not_told() -> None:
    """Told the pads' nominal friction without its 25 % rise towards standstill, the
    observers' true ``Delta mu_BU`` is that rise: 0.25 at rest, next to nothing at speed."""
    plant = load_plant("braked-wheelset")
    told = load_plant("braked-wheelset", {"brake": {"pad_friction_standstill_gain": 0.0}})
    rest, slow, fast = (plant.initial_state(v) for v in (0.0, 6.0, 60.0))
    correction = plant.true_corrections(np.array([rest, slow, fast]), told)
    rise = correction["pad_friction_correction"]
    np.testing.assert_allclose(rise, 0.25 * np.exp(-np.array([0.0, 6.0, 60.0]) / 12.0))
    assert plant.true_corrections(np.array([fast]), plant)["pad_friction_correction"] == [0.0]
    assert sorted(correction) == ["pad_friction_correction", "radius_correction_wheelset"]


def test_a_wheels_true_radius_correction_is_its_radius_over_the_one_told() -> None:
    """Wheels 0.8 % smaller than the model's: each wheel's true correction is -0.008, at
    every state; told the truth, 0."""
    for name in ("running-gear", "braked-wheelset", "locomotive"):
        told = load_plant(name)
        radius_m = told.params.wheel_radius_m  # type: ignore[attr-defined]
        worn = load_plant(name, {"wheel_radius_m": radius_m * 0.992})
        states = np.array([worn.initial_state(v) for v in (0.0, 5.0)])
        corrections = {
            key: series
            for key, series in worn.true_corrections(states, told).items()
            if key.startswith("radius_correction_")
        }
        contacts = told.contact_names
        assert sorted(corrections) == sorted(f"radius_correction_{c}" for c in contacts), name
        for series in corrections.values():
            np.testing.assert_allclose(series, [-0.008, -0.008], rtol=1e-9)
        assert all(
            not c.any()
            for key, c in told.true_corrections(states, told).items()
            if key.startswith("radius_correction_")
        )


def test_locomotive_drive_envelope_limits_torque_and_power() -> None:
    plant = load_plant("locomotive")
    params = plant.params  # type: ignore[attr-defined]
    slow = plant.initial_state(1.0)
    fast = plant.initial_state(20.0)
    assert plant.applied_input(slow, np.array([9e9]))[0] == pytest.approx(
        params.drive.max_torque_nm
    )
    omega_motor = params.gear_ratio * fast[0]
    delivered = plant.applied_input(fast, np.array([-9e9]))[0]
    assert -delivered * omega_motor == pytest.approx(params.drive.max_power_w)


def test_locomotive_steady_slip_force_is_the_stribeck_level() -> None:
    """At steady slip dp/dt = 0 and Fx = (h(vr) sgn(vr) + sigma2 vr) Fz."""
    plant = load_plant("locomotive")
    params = plant.params  # type: ignore[attr-defined]
    lugre = params.friction
    vr, v = 0.8, 10.0
    from railobs.contact.lugre import slip_magnitude_mps, stribeck
    from railobs.contact.polach import full_scale_coefficients

    mu_c = full_scale_coefficients(MU0).friction_ratio_A * MU0
    h = float(stribeck(vr, MU0, mu_c, lugre))
    p = vr * h / (lugre.sigma0_per_m * float(slip_magnitude_mps(vr, lugre)))
    x = np.array([(v + vr) / params.wheel_radius_m, v, p])
    assert plant.derivative(x, np.zeros(1), np.full(1, MU0))[2] == pytest.approx(0.0, abs=1e-12)
    assert lugre.sigma0_per_m * p == pytest.approx(h, rel=1e-5)  # up to the regularisation
    expected = (lugre.sigma0_per_m * p + lugre.sigma2_s_per_m * vr) * params.axle_load_n()
    assert plant.creep_force_n(x, np.full(1, MU0))[0] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("name", PLANTS)
def test_series_of_states_give_the_same_forces_as_one_by_one(name: str) -> None:
    plant = load_plant(name)
    states = np.array(_states(name))
    mu0 = np.full((len(states), len(plant.contact_names)), MU0)
    together = plant.creep_force_n(states, mu0)
    one_by_one = np.array([plant.creep_force_n(x, m) for x, m in zip(states, mu0, strict=True)])
    np.testing.assert_allclose(together, one_by_one, rtol=1e-13)
    np.testing.assert_allclose(
        plant.wheel_speed_mps(states), np.array([plant.wheel_speed_mps(x) for x in states])
    )
