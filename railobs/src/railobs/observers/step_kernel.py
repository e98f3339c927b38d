"""The observer base's per-step checks, compiled (the rules: :mod:`.base`).

Each is a loop over a handful of values; as NumPy calls (a comparison, a
reduction, a ``where``) each would cost a microsecond or more, most of a
step of the cheaper observers. The signatures are explicit, so they compile
at import, never mid-loop; arrays are taken in any layout and read-only.
"""

from __future__ import annotations

import math

import numpy as np
from numba import types

from railobs.arrays import FloatArray
from railobs.compiled import compiled

F8 = types.float64
VALUES = types.Array(types.float64, 1, "A", readonly=True)
INDICES = types.Array(types.int64, 1, "A", readonly=True)
MASK = types.Array(types.boolean, 1, "A", readonly=True)
"""The argument types of the observers' compiled checks (here and in :mod:`.uncertainty`,
:mod:`.radius`): values, indices and masks in any layout, read-only allowed."""


@compiled(VALUES, VALUES, F8)
def fresh_count(values: FloatArray, ages_s: FloatArray, max_age_s: float) -> int:
    """How many values are finite and at most ``max_age_s`` old (a NaN age is not)."""
    count = 0
    for i in range(values.size):
        if ages_s[i] <= max_age_s and math.isfinite(values[i]):
            count += 1
    return count


@compiled(VALUES)
def all_finite(values: FloatArray) -> bool:
    """Whether every value is finite."""
    for i in range(values.size):  # noqa: SIM110 (a loop Numba compiles, not a generator)
        if not math.isfinite(values[i]):
            return False
    return True


@compiled(VALUES, VALUES, VALUES, F8, F8)
def brought_forward(
    measurements: FloatArray, ages_s: FloatArray, rates: FloatArray, max_age_s: float, lag_s: float
) -> FloatArray:
    """``y + (min(age, max_age) + T_lag) dy/dt``: each measured value at now along the model
    (NaN where its age is)."""
    forward = np.empty(measurements.size)
    for i in range(measurements.size):
        age_s = ages_s[i]
        if age_s > max_age_s:
            age_s = max_age_s
        forward[i] = measurements[i] + (age_s + lag_s) * rates[i]
    return forward


@compiled(F8, F8, F8, F8)
def sample_gap_s(last_age_s: float, age_s: float, step_s: float, period_s: float) -> float:
    """If a sample is new, the time since the one before (``period_s`` for the first), else
    NaN: :meth:`.base.Observer.new_samples` for one measurement, from its last step's age,
    this step's and the step since. New: younger than the last would be now, less half a
    period (a held sample ages by the step; a NaN or infinite age is never new)."""
    held_s = last_age_s + step_s if math.isfinite(last_age_s) else math.inf
    if not age_s < held_s - 0.5 * period_s:
        return math.nan
    return held_s - age_s if math.isfinite(held_s) else period_s


@compiled(VALUES, VALUES, F8, F8)
def new_samples(
    last_ages_s: FloatArray, ages_s: FloatArray, step_s: float, period_s: float
) -> tuple[np.ndarray, FloatArray]:
    """:func:`sample_gap_s` of each measurement, and which are new (those not NaN)."""
    new = np.empty(ages_s.size, dtype=np.bool_)
    gaps_s = np.empty(ages_s.size)
    for i in range(ages_s.size):
        gaps_s[i] = sample_gap_s(last_ages_s[i], ages_s[i], step_s, period_s)
        new[i] = not math.isnan(gaps_s[i])
    return new, gaps_s


@compiled(VALUES, VALUES, F8, F8)
def every_sample_new(
    last_ages_s: FloatArray, ages_s: FloatArray, step_s: float, period_s: float
) -> bool:
    """Whether every measurement's sample is new (:func:`new_samples`, with no arrays)."""
    for i in range(ages_s.size):
        if math.isnan(sample_gap_s(last_ages_s[i], ages_s[i], step_s, period_s)):
            return False
    return True


@compiled(F8, F8, F8, F8)
def within_limit(std: float, value: float, floor: float, share: float) -> bool:
    """``sigma <= max(floor, share |value|)`` (:func:`.uncertainty.std_limits`); a NaN
    limit, as NumPy's maximum gives it, is no limit met."""
    limit = share * abs(value)
    if limit < floor:
        limit = floor
    return std <= limit


@compiled(VALUES, VALUES, VALUES, VALUES, MASK, types.boolean[::1])
def limit_validity(
    std: FloatArray,
    values: FloatArray,
    floor: FloatArray,
    share: FloatArray,
    valid: np.ndarray,
    out: np.ndarray,
) -> bool:
    """Whether every estimate is :func:`within_limit`; ``out`` gets ``valid`` and it, per
    estimate (the caller allocates it: cheaper than an array returned to Python)."""
    every = True
    for i in range(std.size):
        certain = within_limit(std[i], values[i], floor[i], share[i])
        out[i] = valid[i] and certain
        every = every and certain
    return every


@compiled(VALUES, VALUES, INDICES, VALUES, VALUES, types.UniTuple(types.float64[::1], 2))
def with_adhesion(
    values: FloatArray,
    std: FloatArray,
    forces: np.ndarray,
    loads_n: FloatArray,
    load_std_rel: FloatArray,
    out: tuple[FloatArray, FloatArray],
) -> None:
    """Into ``out``: the estimates and sigmas, then each creep force's (``forces``: their
    positions) utilised adhesion and its sigma (the equations: :mod:`.adhesion`). The caller
    allocates them (cheaper than arrays returned to Python)."""
    all_values, all_std = out
    n = values.size
    all_values[:n], all_std[:n] = values, std
    for k in range(forces.size):
        adhesion = abs(values[forces[k]]) / loads_n[k]
        all_values[n + k] = adhesion
        all_std[n + k] = math.hypot(std[forces[k]] / loads_n[k], adhesion * load_std_rel[k])
