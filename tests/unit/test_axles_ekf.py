"""axles-ekf on a vehicle built here: four axles braking a train together, one of them
sliding away. The truth is exact, so what is asserted is what the axles tell of the speed,
that a sliding axle is left out, and that the flags say what the observer lacks."""

from collections.abc import Callable

import numpy as np
import pytest

from railobs.observers import Health, ObserverSettings, build_observer
from railobs.plants import load_plant
from railobs.plants.four_axle import FourAxlePlant

PLANT = load_plant("four-axle")
assert isinstance(PLANT, FourAxlePlant)
PARAMS = PLANT.params
RATE_HZ = 500.0
DECELERATION_MPS2 = 0.6


def _brake(
    slide_mps: Callable[[float], float],
    duration_s: float,
    *,
    accelerometer: bool,
    start_speed_mps: float = 20.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[int]]:
    """Each tick's true speed, estimate, sigma, valid flag and health.

    The train slows at ``DECELERATION_MPS2``; axles 2-4 roll, axle 1 runs ``slide_mps(t)``
    behind the vehicle. Each motor's torque is what its axle's balance needs:
    ``n_g T_k = R F_k + J alpha_k``, the creep forces summing to ``M a + F_R``.
    """
    r, j, n_g = PARAMS.wheel_radius_m, PARAMS.wheel_inertia_kgm2(), PARAMS.gear_ratio
    observer = build_observer(
        "axles-ekf",
        PLANT,
        settings=ObserverSettings(rate_hz=RATE_HZ),
        tuning=None,
        initial_speed_mps=start_speed_mps,
        initial_mu0=0.3,
    )
    rng = np.random.default_rng(3)
    dt = 1.0 / RATE_HZ
    truth, estimate, sigma, valid, health = [], [], [], [], []
    speed_index = observer.estimate_names.index("vehicle_speed_mps")
    for k in range(1, int(duration_s * RATE_HZ) + 1):
        t = k * dt
        v = start_speed_mps - DECELERATION_MPS2 * t
        slide = np.array([slide_mps(t), 0.0, 0.0, 0.0])
        slide_rate = np.array([(slide_mps(t) - slide_mps(t - dt)) / dt, 0.0, 0.0, 0.0])
        omega = (v - slide) / r
        alpha = (-DECELERATION_MPS2 - slide_rate) / r
        force = -(PARAMS.mass_kg * DECELERATION_MPS2 + PARAMS.resistance().force_n(v)) / 4.0
        torque = (r * force + j * alpha) / n_g
        sampled = k % 5 == 0  # the sensors at 100 Hz
        ages = np.full(4, (k % 5) * dt)
        inputs = np.append(torque + rng.normal(0.0, 20.0, 4), -DECELERATION_MPS2 + 0.02)
        if not accelerometer:
            inputs[4] = np.nan
        measured = np.append(omega + rng.normal(0.0, 0.02, 4) * sampled, np.nan)
        e = observer.step(t, inputs, np.zeros(5), measured, np.append(ages, np.inf))
        truth.append(v)
        estimate.append(e.values[speed_index])
        sigma.append(e.std[speed_index])
        valid.append(e.valid[speed_index])
        health.append(e.health)
    return np.array(truth), np.array(estimate), np.array(sigma), np.array(valid), health


def _ramp(start_s: float, rate_mps2: float, most_mps: float) -> Callable[[float], float]:
    return lambda t: float(np.clip((t - start_s) * rate_mps2, 0.0, most_mps))


@pytest.mark.parametrize("accelerometer", [True, False])
def test_an_axle_sliding_away_does_not_drag_the_speed_with_it(accelerometer: bool) -> None:
    """Axle 1 slides 3 m/s behind the train from 2 s; the other three roll: the speed holds
    within 1 % (and its own 3 sigma) and stays valid."""
    truth, estimate, sigma, valid, _ = _brake(
        _ramp(2.0, 6.0, 3.0), 6.0, accelerometer=accelerometer
    )
    error = np.abs(estimate - truth)
    assert valid[-1000:].all()
    assert np.max(error[valid] / truth[valid]) < 0.01
    assert np.mean(error[valid] > 3.0 * sigma[valid]) < 0.01


def test_without_an_accelerometer_its_bias_is_never_valid_and_no_radar_is_no_fault() -> None:
    """A vehicle without the optional sensors: the bias is flagged not valid throughout, and
    a missing radar does not flag the steps' measurements stale."""
    observer = build_observer(
        "axles-ekf",
        PLANT,
        settings=ObserverSettings(rate_hz=RATE_HZ),
        tuning=None,
        initial_speed_mps=10.0,
        initial_mu0=0.3,
    )
    bias = observer.estimate_names.index("accelerometer_bias_mps2")
    omega = np.full(4, 10.0 / PARAMS.wheel_radius_m)
    for k in range(1, 400):
        inputs = np.array([0.0, 0.0, 0.0, 0.0, np.nan])
        e = observer.step(
            k / RATE_HZ,
            inputs,
            np.zeros(5),
            np.append(omega, np.nan),
            np.array([0.0, 0.0, 0.0, 0.0, np.inf]),
        )
        assert not e.valid[bias]
        assert not e.health & Health.MEASUREMENT_STALE
        assert not e.health & Health.INPUT_STALE


def test_the_axles_ekf_is_the_four_axle_vehicles_default_observer() -> None:
    from railobs.plants import PLANTS

    assert PLANTS["four-axle"].default_observer == "axles-ekf"
