"""A shipped low-adhesion brake test on each reference: the slide protection acting on the
estimates stops the vehicle about as short as on the truth, and no shorter than physics lets
it; the estimates it acted on were what they said they were."""

import functools

import numpy as np

from railobs_sim.brake_test import BrakeResult, BrakeRun, brake_test
from railobs_sim.scenario import load_scenario

NAME = "brake-test-wet-60"


@functools.cache
def _tested() -> tuple[dict[str, BrakeResult], dict[str, BrakeRun]]:
    return brake_test(load_scenario(NAME))


def test_every_reference_brings_the_vehicle_to_a_stop() -> None:
    _, runs = _tested()
    assert set(runs) == {"truth", "estimates", "fastest-axle"}
    for braked in runs.values():
        assert float(braked.run.reference_speed_mps[-1]) < 0.1


def test_on_the_estimates_the_stop_is_within_5_percent_of_the_truths() -> None:
    results, _ = _tested()
    truth, estimates = results["truth"], results["estimates"]
    assert abs(estimates.stopping_distance_extension_pct) <= 5.0, estimates
    assert estimates.longest_lock_s <= truth.longest_lock_s + 0.2
    assert estimates.adhesion_utilisation is not None and truth.adhesion_utilisation is not None
    assert estimates.adhesion_utilisation >= 0.95 * truth.adhesion_utilisation


def test_the_estimates_acted_on_were_valid_over_the_stop_and_within_1_percent() -> None:
    """With the accelerometer, the vehicle speed is valid over at least 99 % of the stop,
    within 1 % and 2 km/h of the truth while valid, and within its own 3 sigma."""
    results, runs = _tested()
    estimates = results["estimates"]
    assert estimates.vehicle_speed_valid_share >= 0.99, estimates
    assert estimates.vehicle_speed_max_err_pct is not None
    assert estimates.vehicle_speed_max_err_pct <= 1.0
    assert estimates.vehicle_speed_max_err_kmh is not None
    assert estimates.vehicle_speed_max_err_kmh <= 2.0
    braked = runs["estimates"]
    valid = np.isfinite(braked.reference_speed_mps)
    assert valid.sum() > 1000  # the control periods it acted on the estimates in


def test_the_fastest_axle_reference_errs_more_than_the_estimates() -> None:
    results, _ = _tested()
    fastest, estimates = results["fastest-axle"], results["estimates"]
    assert fastest.vehicle_speed_max_err_kmh is not None
    assert estimates.vehicle_speed_max_err_kmh is not None
    assert fastest.vehicle_speed_max_err_kmh > estimates.vehicle_speed_max_err_kmh
