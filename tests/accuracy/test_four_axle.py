"""Plant D's shipped cases: the axles meet a stretch given by distance one after the other,
the rail they clean is kinder to those behind, and the truth is Radau's."""

import functools

import numpy as np
import pytest

from railobs.runfile import Run
from railobs_sim.evaluate import build_for, score
from railobs_sim.reference import integration_error
from railobs_sim.runner import simulate
from railobs_sim.scenario import Scenario, load_scenario

AXLES = ("axle1", "axle2", "axle3", "axle4")


@functools.cache
def _simulated(name: str) -> tuple[Scenario, Run]:
    scenario = load_scenario(name)
    return scenario, simulate(scenario)


def _slip_mps(run: Run, axle: int) -> np.ndarray:
    return np.asarray(run.wheel_speed_mps[:, axle] - run.reference_speed_mps)


def test_in_traction_the_axles_meet_the_low_stretch_in_turn_and_slip_away() -> None:
    """Paper 3's case 1 on four axles: each axle's friction falls to 0.06 when it reaches the
    stretch, the leading one first, and with no slip control each one then slips away."""
    scenario, run = _simulated("four-axle-case1")
    reached = [float(run.time_s[np.argmax(run.mu0[:, k] < 0.1)]) for k in range(4)]
    assert all(np.diff(reached) > 0), reached
    positions = scenario.plant.contact_positions_m()
    assert reached[3] - reached[0] == pytest.approx(
        (positions[3] - positions[0])
        / float(np.interp(reached[0], run.time_s, run.reference_speed_mps)),
        rel=0.1,
    )
    for k, at in enumerate(reached):
        later = run.time_s > at + 2.0
        assert np.min(_slip_mps(run, k)[later]) > 5.0  # running away on the low stretch


def test_in_braking_the_trailing_axles_meet_a_rail_the_leading_one_cleaned() -> None:
    """Case 2 on four axles: on the contaminated stretch (0.06) the k-th axle sees
    0.06 + 0.34 (1 - exp(-k / 3)); the leading axle slides and its slide control acts, and the
    vehicle stops."""
    _, run = _simulated("four-axle-case2")
    seen = run.mu0.min(axis=0)  # each axle's friction on the stretch
    np.testing.assert_allclose(seen, 0.06 + 0.34 * (1 - np.exp(-np.arange(4) / 3.0)), atol=1e-9)
    assert np.min(_slip_mps(run, 0)) < -0.5  # the leading axle slid
    assert float(run.reference_speed_mps[-1]) < 0.1  # and the vehicle stopped


@pytest.mark.parametrize("name", ["four-axle-case1", "four-axle-case2"])
def test_the_four_axle_truth_is_within_its_stated_bound_of_radau(name: str) -> None:
    scenario, run = _simulated(name)
    error = integration_error(scenario, run)
    assert error.within_bound, error


def test_axles_ekf_under_a_slide_protections_torque_steps_is_within_its_sigma() -> None:
    """The soap brake test on the truth reference: the slide protection cuts and restores
    each axle's braking torque every 20 ms, and ``F = (n_g T - J alpha) / R`` and the axle's
    speed are off until the axle filter's acceleration follows. Each force's, friction's
    and axle speed's sigma holds that (6 % of a force's valid ticks were beyond 3 sigma, 15 %
    of a friction's and 1.6 % of an axle speed's, while it did not)."""
    scenario, run = _simulated("brake-test-soap-80")
    metrics = score(build_for("axles-ekf", scenario, run), run)[0].as_dict()
    for axle in AXLES:
        speed = f"omega_{axle}_radps"
        assert metrics["not_valid_share"][speed] <= 0.2, axle
        assert metrics["valid_beyond_3sigma"][speed] <= 0.01, axle
        force = f"creep_force_{axle}_n"
        assert metrics["not_valid_share"][force] <= 0.1, axle
        assert metrics["valid_beyond_3sigma"][force] <= 0.01, axle
        assert metrics["coverage"][force] >= 0.95, axle
    frictions = [metrics["valid_beyond_3sigma"][f"mu_{axle}"] for axle in AXLES]
    assert any(share is not None for share in frictions)  # some friction was observable
    assert all(share is None or share <= 0.01 for share in frictions), frictions
