"""The observers on the papers' scenarios: what they reach, measured by running them.

The bounds are the product's accuracy targets (and paper 2's own figures where it names them).
"""

import functools
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from railobs.metrics import Metrics
from railobs.observers import load_tuned_file
from railobs.observers.ekf_pe import EkfPeTuning, EstimatorLaw
from railobs_sim.evaluate import build_for, score
from railobs_sim.runner import simulate
from railobs_sim.scenario import bundled_scenarios, load_scenario, parse_scenario, resolve

TUNED = Path(__file__).resolve().parents[2] / "docs" / "tuned"
PAPER2 = sorted(name for name in bundled_scenarios() if name.startswith("paper2-"))


@functools.cache
def _simulated(name: str):  # type: ignore[no-untyped-def]
    scenario = load_scenario(name)
    return scenario, simulate(scenario)


def _metrics(name: str, observer: str, tuning: object = None) -> Metrics:
    scenario, recorded = _simulated(name)
    return score(build_for(observer, scenario, recorded, tuning), recorded)[0]


@functools.cache
def _tuned_ekf_pe() -> object:
    return load_tuned_file(TUNED / "ekf-pe.toml")[1]


@pytest.mark.parametrize("case", [1, 2, 3])
def test_paper1_speeds_within_half_a_percent(case: int) -> None:
    metrics = _metrics(f"paper1-case{case}", "ekf-pe", _tuned_ekf_pe())
    assert metrics.finite
    assert metrics.speed_rms_rel_err_pct is not None and metrics.speed_rms_rel_err_pct <= 0.5


@pytest.mark.parametrize("case", [1, 2])
def test_paper1_friction_follows_the_drops(case: int) -> None:
    metrics = _metrics(f"paper1-case{case}", "ekf-pe", _tuned_ekf_pe())
    assert metrics.mu_mae is not None and metrics.mu_mae <= 0.02
    assert metrics.creep_force_err_norm is not None and metrics.creep_force_err_norm <= 0.05


def test_paper1_returning_to_the_belief_recovers_the_friction_after_a_drop() -> None:
    """A pure integral stays near 0.25 in braking after the second drop (true 0.3)."""
    returning = _metrics("paper1-case1", "ekf-pe", EkfPeTuning())
    integral = _metrics("paper1-case1", "ekf-pe", EkfPeTuning(belief_return_s=math.inf))
    assert returning.mu_mae is not None and integral.mu_mae is not None
    assert returning.mu_mae < 0.7 * integral.mu_mae


def test_paper1_integral_reading_beats_the_proportional_one() -> None:
    integral = _metrics("paper1-case1", "ekf-pe", EkfPeTuning())
    proportional = _metrics("paper1-case1", "ekf-pe", EkfPeTuning(law=EstimatorLaw.PROPORTIONAL))
    assert integral.mu_mae is not None and proportional.mu_mae is not None
    assert integral.mu_mae < 0.6 * proportional.mu_mae


@pytest.mark.parametrize("name", PAPER2)
def test_paper2_observers_against_the_optimised_model(name: str) -> None:
    open_loop = _metrics(name, "open-loop")
    pe_pi = _metrics(name, "pe-pi")
    disturbance = _metrics(name, "disturbance-kf")
    assert open_loop.brake_distance_err_m is not None and pe_pi.brake_distance_err_m is not None
    assert pe_pi.brake_distance_err_m <= 0.1 * open_loop.brake_distance_err_m  # >= 90 % better
    assert disturbance.creep_force_err_norm is not None
    assert disturbance.creep_force_err_norm < 0.39  # paper 2's own mean
    assert disturbance.brake_distance_err_m is not None
    assert disturbance.brake_distance_err_m <= 0.16  # paper 2's own maximum


def test_paper2_disturbance_observer_brake_distance_mean() -> None:
    errors = [_metrics(name, "disturbance-kf").brake_distance_err_m for name in PAPER2]
    assert all(e is not None for e in errors)
    assert sum(errors) / len(errors) <= 0.08  # type: ignore[arg-type]  # paper 2's mean


def test_paper2_disturbance_observer_follows_the_pads_rise_towards_standstill() -> None:
    """The observer is not told that the pads' friction rises 25 % towards standstill: its pad
    correction must follow that rise, where a braking ends and its brake distance is made
    (below 12 m/s, ``pad_friction_speed_scale_mps``). With the pads' walk at 1e-3/s it was off
    by 0.062 on average there; at 1e-2/s (the default) by 0.030."""
    scenario, recorded = _simulated("paper2-dry-160")
    _, estimates = score(build_for("disturbance-kf", scenario, recorded), recorded)
    wheel_mps = np.interp(estimates.time_s, recorded.time_s, recorded.wheel_speed_mps[:, 0])
    true_correction = recorded.true_corrections["pad_friction_correction"]
    correction = np.interp(estimates.time_s, recorded.time_s, true_correction)
    braking = estimates.time_s > recorded.time_s[np.argmax(recorded.reference_speed_mps)]
    rise_below_mps = scenario.plant.params.brake.pad_friction_speed_scale_mps
    ending = braking & (wheel_mps > 0.5) & (wheel_mps < rise_below_mps)
    lag = estimates.column("pad_friction_correction")[ending] - correction[ending]
    assert ending.sum() > 1000  # the braking's end is in the run
    assert float(np.mean(np.abs(lag))) <= 0.045


@pytest.mark.parametrize("case", [1, 2])
def test_paper3_vehicle_speed_within_the_bound_where_the_naive_one_fails(case: int) -> None:
    """3 % above 10 km/h (assumed: the standards give no citable number)."""
    robust = _metrics(f"paper3-case{case}", "robust-lmi")
    naive = _metrics(f"paper3-case{case}", "wheel-speed")
    assert robust.finite and naive.finite
    assert robust.vehicle_speed_max_err_pct is not None
    assert naive.vehicle_speed_max_err_pct is not None
    assert robust.vehicle_speed_max_err_pct <= 3.0 < naive.vehicle_speed_max_err_pct


def _heavier_locomotive(told: bool):  # type: ignore[no-untyped-def]
    """Paper 3's braking case on a train 15 % heavier than the bundled parameters, the
    observers told so or told the bundled mass (``[observer.model]``)."""
    document = tomllib.loads(resolve("paper3-case2").read_text(encoding="utf-8"))
    document["plant"] = {**document.get("plant", {}), "mass_kg": 1.15 * 72000.0}
    observer = document.setdefault("observer", {})
    observer["model"] = {**observer.get("model", {}), "mass_kg": 72000.0}
    if told:
        del observer["model"]["mass_kg"]  # told nothing apart: told the plant's own
    scenario = parse_scenario(document, source="paper3-case2, 15 % heavier")
    recorded = simulate(scenario)
    return build_for("robust-lmi", scenario, recorded), recorded


def test_robust_lmi_told_another_mass_is_synthesised_anew_for_it() -> None:
    """A nominal mass from the scenario, not only the bundled file's."""
    told, recorded = _heavier_locomotive(told=True)
    untold, _ = _heavier_locomotive(told=False)
    assert told.synthesised_anew and not untold.synthesised_anew
    told_metrics, untold_metrics = score(told, recorded)[0], score(untold, recorded)[0]
    told_error, untold_error = (
        told_metrics.vehicle_speed_max_err_pct,
        untold_metrics.vehicle_speed_max_err_pct,
    )
    assert told_error is not None and untold_error is not None
    assert told_metrics.speed_rms_rel_err_pct <= 3.0 < untold_metrics.speed_rms_rel_err_pct
    assert told_error <= untold_error / 10.0  # the untold mass: its worst error is ~100 %
