"""The rate-of-change check on measured speeds, on the running gear's bounds."""

import numpy as np

from railobs.plants import load_plant
from railobs_gateway.plausibility import SpeedPlausibility

PLANT = load_plant("running-gear")
CHANNELS = [*PLANT.state_names, *PLANT.input_names]
"""A store of the five speeds and the four motor torques."""


def _values(wheel_1: float, torque_nm: float = 1.0) -> np.ndarray:
    return np.array([wheel_1, 40.0, 40.0, 40.0, 22.0, *[torque_nm] * 4])


def test_a_jump_is_refused_once_per_sample_and_taken_once_the_plant_could_have_got_there() -> None:
    check = SpeedPlausibility(PLANT, CHANNELS)
    fresh = np.zeros(len(CHANNELS))
    assert check(_values(40.0), fresh, 0.0) == []
    assert check(_values(60.0), fresh, 0.002) == [0]  # ~1 rad/s was possible in 2 ms
    assert check(_values(60.0), fresh + 0.002, 0.004) == [0]  # the same sample, seen again
    assert check.refused == 1
    bound = float(PLANT.max_rates(_values(40.0)[:5], np.ones(4))[0])
    later = 0.002 + 20.0 / bound  # by then the wheel could have gained 20 rad/s
    assert check(_values(60.0), fresh, later) == []
    assert check.refused == 1


def test_what_the_torque_allows_is_taken() -> None:
    check = SpeedPlausibility(PLANT, CHANNELS)
    fresh = np.zeros(len(CHANNELS))
    check(_values(40.0, torque_nm=10.0), fresh, 0.0)
    step = 0.9 * float(PLANT.max_rates(_values(40.0)[:5], np.full(4, 10.0))[0]) * 0.01
    assert check(_values(40.0 + step + 2.0, torque_nm=10.0), fresh, 0.01) == []  # with slack


def test_without_its_torque_a_speed_is_not_judged() -> None:
    check = SpeedPlausibility(PLANT, CHANNELS)
    fresh = np.zeros(len(CHANNELS))
    missing = _values(40.0, torque_nm=np.nan)
    assert check(missing, fresh, 0.0) == []
    assert check(_values(300.0, torque_nm=np.nan), fresh, 0.002) == []
