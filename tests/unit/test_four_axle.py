"""Plant D, the four-axle vehicle: the lumped locomotive when its axles are alike, the loads
its effort shifts, and a track each axle meets at its own place."""

import numpy as np
import pytest

from railobs.plants import load_plant
from railobs_sim.track import Track

MU0 = 0.25


def _alike(speed_mps: float, slip_mps: float, bristle_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The same state for the four-axle vehicle (every axle alike) and the lumped locomotive."""
    loco = load_plant("locomotive")
    radius = loco.params.wheel_radius_m  # type: ignore[attr-defined]
    omega = (speed_mps + slip_mps) / radius
    four = np.concatenate([np.full(4, omega), [speed_mps, 12.0], np.full(4, bristle_m)])
    return four, np.array([omega, speed_mps, bristle_m])


@pytest.mark.parametrize(
    ("speed_mps", "slip_mps", "torque_nm"),
    [(10.0, 0.05, 3000.0), (20.0, -0.4, -5227.0), (0.5, 1.5, 5227.0), (3.0, 0.0, 0.0)],
)
def test_alike_axles_without_load_shift_are_the_lumped_locomotive(
    speed_mps: float, slip_mps: float, torque_nm: float
) -> None:
    four_axle = load_plant("four-axle", {"centre_of_gravity_m": 0.0})
    loco = load_plant("locomotive")
    x4, x1 = _alike(speed_mps, slip_mps, 2e-6)
    rate4 = four_axle.derivative(x4, np.full(4, torque_nm), np.full(4, MU0))
    rate1 = loco.derivative(x1, np.array([torque_nm]), np.array([MU0]))
    np.testing.assert_allclose(rate4[:4], rate1[0], rtol=1e-12)
    assert rate4[4] == pytest.approx(rate1[1], rel=1e-12)
    assert rate4[5] == speed_mps  # the distance runs with the vehicle
    np.testing.assert_allclose(rate4[6:], rate1[2], rtol=1e-12)
    np.testing.assert_allclose(
        four_axle.creep_force_n(x4, np.full(4, MU0)),
        loco.creep_force_n(x1, np.array([MU0]))[0],
        rtol=1e-12,
    )


def test_traction_unloads_the_leading_axle_of_each_bogie_and_the_front_bogie() -> None:
    plant = load_plant("four-axle")
    params = plant.params  # type: ignore[attr-defined]
    traction, _ = _alike(10.0, 0.3, 3e-5)  # every axle slipping forward: a tractive effort
    loads = plant.normal_force_n(traction, np.full(4, MU0))
    forces = plant.creep_force_n(traction, np.full(4, MU0))
    assert forces.sum() > 0
    assert loads.sum() == pytest.approx(params.mass_kg * 9.81, rel=1e-12)
    assert loads[0] < loads[1] and loads[2] < loads[3]  # each bogie's leading axle unloads
    assert loads[0] + loads[1] < loads[2] + loads[3]  # and the front bogie
    np.testing.assert_allclose(forces / loads, forces[0] / loads[0], rtol=1e-12)  # Fx = a Fz
    braking, _ = _alike(10.0, -0.3, -3e-5)
    assert plant.normal_force_n(braking, np.full(4, MU0))[0] > params.mass_kg * 9.81 / 4
    rolling, _ = _alike(10.0, 0.0, 0.0)
    np.testing.assert_allclose(
        plant.normal_force_n(rolling, np.full(4, MU0)), params.mass_kg * 9.81 / 4, rtol=1e-9
    )


def test_each_axle_meets_a_track_given_by_distance_at_its_own_place() -> None:
    plant = load_plant("four-axle")
    positions = plant.contact_positions_m()
    np.testing.assert_allclose(np.diff(positions), [2.5, 5.5, 2.5])  # a Bo'Bo': 2.5 m, 8 m pivots
    track = Track.build(
        None, (0.0, 100.0, 100.001), (0.3, 0.3, 0.05), {}, plant.contact_names,
        source="test", positions_m=positions,
    )  # fmt: skip
    ahead = 100.0 + positions[3] - positions[0]
    mu = track.mu0(0.0, 101.0)
    np.testing.assert_allclose(mu, [0.05, 0.3, 0.3, 0.3])  # only the leading axle is on it
    np.testing.assert_allclose(track.mu0(0.0, ahead + 1.0), 0.05)
    sampled = track.sample(np.zeros(2), np.array([101.0, ahead + 1.0]))
    np.testing.assert_allclose(sampled, [mu, np.full(4, 0.05)])


def test_each_passing_axle_conditions_the_rail_for_those_behind() -> None:
    plant = load_plant("four-axle")
    track = Track.build(
        None, (0.0,), (0.05,), {}, plant.contact_names, source="test",
        positions_m=plant.contact_positions_m(), clean_mu0=0.35, conditioning_axles=3.0,
    )  # fmt: skip
    mu = track.mu0(0.0, 500.0)
    expected = 0.05 + 0.30 * (1.0 - np.exp(-np.arange(4) / 3.0))
    np.testing.assert_allclose(mu, expected)
    assert mu[0] == 0.05 and np.all(np.diff(mu) > 0)


def test_a_rigs_wheels_all_see_the_track_at_once() -> None:
    """Contacts at no distance apart (a rig's wheels on one roller) see the same friction,
    and a track without conditioning is what it was: the profile plus the offsets."""
    plant = load_plant("running-gear")
    track = Track.build(
        None, (0.0, 10.0), (0.3, 0.1), {"lr": 0.05}, plant.contact_names, source="test",
        positions_m=plant.contact_positions_m(),
    )  # fmt: skip
    np.testing.assert_allclose(track.mu0(0.0, 5.0), [0.25, 0.2, 0.2, 0.2])


def test_a_grade_pulls_the_vehicle_back_uphill_by_its_sine_and_the_accelerometer_feels_it(
    tmp_path,  # type: ignore[no-untyped-def]
) -> None:
    import dataclasses

    from railobs.plants.four_axle import DISTANCE, Grade
    from railobs_sim.runner import simulate
    from railobs_sim.scenario import load_scenario, resolve

    level = load_plant("four-axle")
    uphill = dataclasses.replace(level, grade=Grade((0.0, 100.0), (0.0, 20.0)))  # type: ignore[type-var]
    x, _ = _alike(15.0, 0.0, 0.0)
    x[DISTANCE] = 150.0  # past the profile's end: held at 20 per mille
    pull = 9.81 * 0.02 / np.sqrt(1.0 + 0.02**2)
    for plant in (level, uphill):
        assert plant.grade_pull_mps2(x) == pytest.approx(0.0 if plant is level else pull)
    rate_level = level.derivative(x, np.zeros(4), np.full(4, MU0))
    rate_uphill = uphill.derivative(x, np.zeros(4), np.full(4, MU0))
    assert rate_level[4] - rate_uphill[4] == pytest.approx(pull, rel=1e-9)
    np.testing.assert_allclose(rate_uphill[:4], rate_level[:4], rtol=1e-12)  # the axles: as level

    # a coast on the grade, the accelerometer (bias and noise off) reading dv/dt + g sin(theta)
    text = resolve("four-axle-case2").read_text(encoding="utf-8")
    assert "[sensors.accelerometer]" not in text and "[track.grade]" not in text
    text += (
        "\n[track.grade]\ndistance_m = [0.0]\nper_mille = [20.0]\n"
        "[sensors.accelerometer]\npresent = true\nbias_drift_mps2 = 0.0\nnoise_mps2 = 0.0\n"
        "resolution_mps2 = 1e-6\n"
    )
    path = tmp_path / "grade.toml"
    path.write_text(text, encoding="utf-8")
    scenario = load_scenario(path)
    assert scenario.observer_plant.grade_pull_mps2(x) == 0.0  # the observers are not told
    run = simulate(scenario)
    speed = run.state_of("vehicle_speed_mps")
    reading = run.measurements["vehicle_acceleration_mps2"]
    dvdt = np.interp(reading.time_s, run.time_s, np.gradient(speed, run.time_s))
    np.testing.assert_allclose(reading.value - dvdt, pull, atol=2e-3)
