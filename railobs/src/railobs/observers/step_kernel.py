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


@compiled(VALUES, VALUES, VALUES, VALUES)
def within_limits(
    std: FloatArray, values: FloatArray, floor: FloatArray, share: FloatArray
) -> tuple[np.ndarray, bool]:
    """Per estimate ``sigma <= max(floor, share |value|)`` (:func:`.uncertainty.std_limits`),
    and whether all are."""
    certain = np.empty(std.size, dtype=np.bool_)
    every = True
    for i in range(std.size):
        limit = share[i] * abs(values[i])
        if limit < floor[i]:  # as NumPy's maximum: a NaN limit stays NaN
            limit = floor[i]
        certain[i] = std[i] <= limit
        every = every and certain[i]
    return certain, every


@compiled(VALUES, VALUES, INDICES, VALUES, VALUES)
def with_adhesion(
    values: FloatArray,
    std: FloatArray,
    forces: np.ndarray,
    loads_n: FloatArray,
    load_std_rel: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """The estimates and sigmas, then each creep force's (``forces``: their positions)
    utilised adhesion and its sigma (the equations: :mod:`.adhesion`)."""
    n, extra = values.size, forces.size
    all_values, all_std = np.empty(n + extra), np.empty(n + extra)
    all_values[:n], all_std[:n] = values, std
    for k in range(extra):
        adhesion = abs(values[forces[k]]) / loads_n[k]
        all_values[n + k] = adhesion
        all_std[n + k] = math.hypot(std[forces[k]] / loads_n[k], adhesion * load_std_rel[k])
    return all_values, all_std
