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


def _stated_rule(
    values: list[np.ndarray], ages: list[np.ndarray], times: list[float]
) -> list[list[int]]:
    """The module's bound as its docstring states it, asked of the plant on every tick: what
    the check must refuse, tick by tick."""
    checked = [i for i, name in enumerate(CHANNELS) if name in PLANT.state_names]
    taken = dict.fromkeys(checked, np.nan)
    taken_at = dict.fromkeys(checked, -np.inf)
    refused = []
    for y, age, t_s in zip(values, ages, times, strict=True):
        u = y[len(PLANT.state_names) :]
        x = np.where(np.isfinite(y[: len(PLANT.state_names)]), y[: len(PLANT.state_names)], 0.0)
        rates = PLANT.max_rates(x, u) if np.isfinite(u).all() else None
        too_fast = []
        for i in checked:
            sampled = t_s - age[i]
            if not (np.isfinite(y[i]) and np.isfinite(sampled)):
                continue
            if rates is not None and np.isfinite(taken[i]):
                allowed = rates[i] * (sampled - taken_at[i])
                if abs(y[i] - taken[i]) > allowed + 0.05 * abs(taken[i]) + 0.5:
                    too_fast.append(i)
                    continue
            taken[i], taken_at[i] = y[i], sampled
        refused.append(too_fast)
    return refused


def test_it_refuses_exactly_what_the_stated_bound_refuses_on_jumps_drifts_and_gaps() -> None:
    """Asked of the plant only when a value moved beyond the slack, it decides as the bound
    asked on every tick: random walks with jumps, samples older than the last taken, NaN
    speeds and torques, and a torque beyond any motor's."""
    rng = np.random.default_rng(7)
    ticks = 4000
    speeds = 40.0 + np.cumsum(rng.normal(0.0, 0.05, (ticks, 5)), axis=0)
    jumps = rng.random((ticks, 5)) < 0.01
    speeds[jumps] += rng.choice([-1.0, 1.0], jumps.sum()) * rng.uniform(0.5, 30.0, jumps.sum())
    speeds[rng.random((ticks, 5)) < 0.005] = np.nan
    torques = rng.normal(0.0, 5.0, (ticks, 4))
    torques[rng.random((ticks, 4)) < 0.005] = np.nan
    torques[rng.random((ticks, 4)) < 0.002] = np.inf
    values = [np.concatenate([s, q]) for s, q in zip(speeds, torques, strict=True)]
    ages = [np.where(rng.random(9) < 0.05, rng.uniform(0.0, 0.02, 9), 0.0) for _ in range(ticks)]
    times = list(np.arange(ticks) * 1e-3)
    check = SpeedPlausibility(PLANT, CHANNELS)
    decided = [check(y, age, t) for y, age, t in zip(values, ages, times, strict=True)]
    expected = _stated_rule(values, ages, times)
    assert decided == expected
    assert sum(map(len, expected)) > 50  # jumps were refused, not only taken
