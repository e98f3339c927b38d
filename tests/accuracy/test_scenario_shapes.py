"""The shipped scenarios reproduce the shapes the papers report (docs/model.md sec. 7)."""

import functools

import numpy as np
import pytest

from railobs.runfile import Run
from railobs_sim.runner import simulate
from railobs_sim.scenario import bundled_scenarios, load_scenario


@functools.cache
def _run(name: str) -> Run:
    return simulate(load_scenario(name))


def _window(run: Run, start_s: float, end_s: float) -> np.ndarray:
    return (run.time_s >= start_s) & (run.time_s <= end_s)


def test_paper1_fig3_shape() -> None:
    """About 5 m/s near 5.4 s, standstill near 16 s, ~23 N accelerating and ~16 N braking,
    reduced acceleration in the first friction drop, no wheel run-away."""
    run = _run("paper1-case1")
    v = run.reference_speed_mps
    t = run.time_s
    reached = t[np.argmax(v >= 0.99 * 5.0)]
    assert 4.5 <= reached <= 5.6
    assert 4.9 <= v.max() <= 5.1
    moving = np.nonzero(v > 0.05)[0]
    assert 15.3 <= t[moving[-1]] <= 16.6

    force = run.creep_force_n
    accelerating = np.median(force[_window(run, 1.0, 2.9)], axis=0)
    braking = np.median(force[_window(run, 10.2, 15.0)], axis=0)
    np.testing.assert_allclose(accelerating, 23.0, atol=1.5)
    np.testing.assert_allclose(braking, -16.0, atol=1.5)

    acceleration = np.gradient(v, t)
    normal = np.mean(acceleration[_window(run, 1.0, 2.9)])
    in_drop = np.mean(acceleration[_window(run, 3.2, 4.2)])
    assert in_drop < 0.8 * normal
    slip = run.wheel_speed_mps - v[:, None]
    assert np.max(np.abs(slip)) < 0.5  # the slip control holds the wheels


def test_paper1_cases_share_the_plant_and_differ_in_the_observer_start() -> None:
    runs = [_run(f"paper1-case{k}") for k in (1, 2, 3)]
    for other in runs[1:]:
        np.testing.assert_array_equal(other.state, runs[0].state)
    beliefs = [(r.meta["observer_initial_speed_mps"], r.meta["observer_initial_mu0"]) for r in runs]
    assert beliefs == [(0.1, 0.3), (0.09, 0.3), (0.1, 0.2)]


PAPER2 = sorted(name for name in bundled_scenarios() if name.startswith("paper2-"))


@pytest.mark.parametrize("name", PAPER2)
def test_paper2_stop_brakings(name: str) -> None:
    run = _run(name)
    v0_kmh = float(name.rsplit("-", 1)[1])
    assert run.reference_speed_mps[0] * 3.6 == pytest.approx(v0_kmh)
    assert run.reference_speed_mps[-1] < 0.06  # stopped
    distance = float(np.trapezoid(run.reference_speed_mps, run.time_s))
    deceleration = (v0_kmh / 3.6) ** 2 / (2 * distance)
    assert 0.5 < deceleration < 1.6  # a service braking, m/s^2
    pressure = run.input[:, 1]
    slide = run.reference_speed_mps - run.wheel_speed_mps[:, 0]
    if "-wet-" in name:
        patch = _window(run, 3.5, 10.0)
        assert pressure[patch].min() < 0.7 * pressure.max()  # WSP released the brake
        assert slide.max() < 3.0  # and kept the wheel from locking
    else:
        assert pressure[run.time_s > 2.0].min() == pytest.approx(3.8)  # no slide on dry rail


def test_paper3_case1_slips_throughout() -> None:
    run = _run("paper3-case1")
    slip = run.wheel_speed_mps[:, 0] - run.reference_speed_mps
    assert np.mean(slip[run.time_s > 1.0] > 0.5) > 0.95
    accelerating = np.diff(run.reference_speed_mps[::1000])
    assert np.all(accelerating > 0)


def test_paper3_case2_slide_control_restores_adhesion() -> None:
    run = _run("paper3-case2")
    slide = run.reference_speed_mps - run.wheel_speed_mps[:, 0]
    assert slide[_window(run, 8.0, 13.0)].max() > 0.3  # the wheels slide on the drop
    assert slide.max() < 3.0  # the control keeps them from locking
    assert slide[_window(run, 14.0, 16.0)].max() < 0.05  # and adhesion returns after it
    torque = run.input[:, 0]
    assert torque[_window(run, 8.0, 13.0)].max() > 0.5 * torque[_window(run, 8.0, 13.0)].min()
    assert run.reference_speed_mps[-1] < 0.06


@pytest.mark.parametrize("name", sorted(bundled_scenarios()))
def test_every_run_is_finite(name: str) -> None:
    run = _run(name)
    for array in (run.state, run.input, run.creep_force_n):
        assert np.all(np.isfinite(array))
    for channel in run.measurements.values():
        assert np.all(np.isfinite(channel.value))
