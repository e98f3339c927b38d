"""mass-ekf on a vehicle built here: a train heavier than the observer is told, whose wheel
rolls, slips, or is held at a steady slip. The truth is exact, so what is asserted is what
the wheel's speed and the motor's torque can tell, and that the valid flag says the rest."""

import math
from collections.abc import Callable

import numpy as np

from railobs.observers import ObserverSettings, build_observer
from railobs.plants import load_plant
from railobs.plants.locomotive import LocomotivePlant

PLANT = load_plant("locomotive")
assert isinstance(PLANT, LocomotivePlant)
PARAMS = PLANT.params
RATE_HZ = 500.0
TRUE_MASS_KG = 1.15 * PARAMS.mass_kg
"""15 % heavier than the observer's model."""


def _drive(
    torque_nm: Callable[[float], float],
    slip_mps: Callable[[float], float],
    duration_s: float,
    start_speed_mps: float = 20.0,
    believed_speed_mps: float | None = None,
    last: list[np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Each tick's true vehicle speed, estimate, its sigma and valid flag.

    The wheel runs ``slip_mps(t)`` ahead of the vehicle; the creep force is what the
    wheel's torque balance leaves: with ``R omega = v + s``,
    ``a = (n_w n_g T / R - n_w J ds/dt / R^2 - F_R) / (M + n_w J / R^2)``. ``last``, if
    given, gets the last tick's values and sigmas.
    """
    r, j, n_w = PARAMS.wheel_radius_m, PARAMS.wheel_inertia_kgm2(), PARAMS.axles
    n_g = PARAMS.gear_ratio
    resistance = PARAMS.resistance()
    observer = build_observer(
        "mass-ekf",
        PLANT,
        settings=ObserverSettings(rate_hz=RATE_HZ),
        tuning=None,
        initial_speed_mps=start_speed_mps if believed_speed_mps is None else believed_speed_mps,
        initial_mu0=0.3,
    )
    dt = 1.0 / RATE_HZ
    v = start_speed_mps
    truth, estimate, sigma, valid = [], [], [], []
    zero = np.zeros(1)
    for k in range(1, int(duration_s * RATE_HZ) + 1):
        t = k * dt
        slip_rate = (slip_mps(t) - slip_mps(t - dt)) / dt
        torque = torque_nm(t)
        a = (n_w * n_g * torque / r - n_w * j * slip_rate / r**2 - resistance.force_n(v)) / (
            TRUE_MASS_KG + n_w * j / r**2
        )
        v += a * dt
        omega = (v + slip_mps(t)) / r
        step = observer.step(t, np.array([torque]), zero, np.array([omega]), zero)
        i = observer.estimate_names.index("vehicle_speed_mps")
        truth.append(v)
        estimate.append(step.values[i])
        sigma.append(step.std[i])
        valid.append(bool(step.valid[i]))
    if last is not None:
        last += [step.values, step.std]
    return np.array(truth), np.array(estimate), np.array(sigma), np.array(valid)


def _braking_steps(t: float) -> float:
    """Braking torque in steps of 500 N m every 2 s (0.3-1 m/s^2): the wheel rolls, and
    shows it."""
    return -500.0 * (1 + min(math.floor(t / 2.0), 3))


def test_a_mass_it_is_not_told_is_learnt_while_the_wheel_rolls() -> None:
    v, estimate, _, valid = _drive(_braking_steps, lambda t: 0.0, 10.0)
    late = slice(int(5.0 * RATE_HZ), None)
    assert valid[late].all()
    assert np.max(np.abs(estimate[late] - v[late]) / v[late]) < 0.005


def test_the_utilised_adhesion_is_over_the_load_of_the_mass_learnt() -> None:
    """The axle's load is the train's weight: once the mass is learnt, the load the adhesion
    is taken over (``|F| / adhesion``) is the true one, 15 % over the model's, within its
    two sigmas; before this the model's load stood for it."""
    last: list[np.ndarray] = []
    _drive(_braking_steps, lambda t: 0.0, 10.0, last=last)
    values, std = last
    names = build_observer(
        "mass-ekf", PLANT, settings=ObserverSettings(rate_hz=RATE_HZ), tuning=None,
        initial_speed_mps=20.0, initial_mu0=0.3,
    ).estimate_names  # fmt: skip
    force, adhesion = (values[names.index(n)] for n in ("creep_force_axle_n", "adhesion_axle"))
    load_n = abs(force) / adhesion
    true_load_n = PARAMS.axle_load_n() * TRUE_MASS_KG / PARAMS.mass_kg
    relative = std[names.index("adhesion_axle")] / adhesion
    assert abs(load_n / true_load_n - 1.0) <= 2.0 * relative
    assert abs(load_n - true_load_n) < 0.25 * abs(PARAMS.axle_load_n() - true_load_n)


def test_a_slide_after_rolling_is_bridged_on_the_learnt_mass() -> None:
    """Rolling for 8 s, then sliding 1.5 m/s behind the train for 5 s."""

    def slip(t: float) -> float:
        return -1.5 * min(max((t - 8.0) / 0.2, 0.0), 1.0) if t < 13.0 else 0.0

    v, estimate, sigma, valid = _drive(_braking_steps, slip, 13.0)
    error = np.abs(estimate - v) / v
    sliding = slice(int(8.0 * RATE_HZ), None)
    assert np.max(error[sliding]) < 0.01  # the slide's 10 % is not taken for the speed
    assert np.all(error[valid] <= 0.03)
    assert np.all(np.abs(estimate - v)[valid] <= 3.0 * sigma[valid])


def test_a_wheel_held_at_a_steady_slip_from_the_start_is_never_taken_as_valid() -> None:
    """A constant torque and a wheel 2 m/s ahead throughout: from one axle's speed this looks
    like rolling, and the speed the observer starts from is not sure enough to tell."""
    v, estimate, _, valid = _drive(lambda t: 3000.0, lambda t: 2.0, 10.0, start_speed_mps=5.0)
    assert not np.any(valid & (np.abs(estimate - v) / v > 0.03))


def test_a_wrong_start_is_corrected_once_a_torque_change_shows_the_wheel_rolls() -> None:
    v, estimate, _, valid = _drive(_braking_steps, lambda t: 0.0, 6.0, believed_speed_mps=18.0)
    assert not valid[: int(1.9 * RATE_HZ)].any()  # 10 % off at first, and says so
    late = slice(int(3.0 * RATE_HZ), None)
    assert valid[late].all()
    assert np.max(np.abs(estimate[late] - v[late]) / v[late]) < 0.01


def test_a_slip_taking_off_while_the_mass_is_not_known_is_not_taken_for_speed() -> None:
    """Full traction from 2.5 m/s with the mass not yet learnt; after 0.5 s the wheel's slip
    takes off, 0.4 m/s in 0.1 s. Until the rolling test sees it the filter follows the
    wheel, and a slip that grows by less than the model's drift over that test's window
    looks like the train's acceleration: the speed is no surer than that drift (without
    it: valid and 3.2 % off)."""
    full = PARAMS.drive.max_torque_nm

    def slip(t: float) -> float:
        return 0.4 * min(max((t - 0.5) / 0.1, 0.0), 1.0) ** 2 + 4.0 * max(t - 0.6, 0.0)

    v, estimate, _, valid = _drive(
        lambda t: full * min(t / 0.3, 1.0), slip, 1.5, start_speed_mps=2.5
    )
    assert not np.any(valid & (np.abs(estimate - v) / v > 0.03))
