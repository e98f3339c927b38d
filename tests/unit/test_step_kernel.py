"""The observers' compiled per-step checks give what their NumPy statements give, bit for bit,
NaN and infinity included (the equations they replace are written out here as NumPy)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from railobs.observers import step_kernel as kernel
from railobs.observers.uncertainty import (
    BIAS_MARGIN,
    EXCESS,
    EXCESS_MARGIN,
    MEAN,
    MEAN_NOISE_SHARE,
    NORMALISED,
    RECENT,
    RECENT_NORMALISED,
    SETTLED_NORMALISED_RMS,
    USUAL,
    Consistency,
    UncertaintySettings,
)

pytestmark = pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
"""The NumPy references meet NaN and infinity on purpose."""
RNG = np.random.default_rng(20261224)
ODD = np.array([math.nan, math.inf, -math.inf, 0.0, -0.0])


def _values(n: int) -> np.ndarray:
    """Ordinary values with a few NaN and infinite ones among them."""
    values = RNG.normal(0.0, 2.0, n)
    odd = RNG.random(n) < 0.2
    values[odd] = RNG.choice(ODD, odd.sum())
    return values


def _ages(n: int) -> np.ndarray:
    ages = RNG.uniform(0.0, 0.04, n)
    odd = RNG.random(n) < 0.2
    ages[odd] = RNG.choice(np.array([math.nan, math.inf]), odd.sum())
    return ages


@pytest.mark.parametrize("n", [0, 1, 5, 9])
def test_the_fresh_count_is_the_finite_values_young_enough(n: int) -> None:
    for _ in range(200):
        values, ages = _values(n), _ages(n)
        assert kernel.fresh_count(values, ages, 0.02) == np.sum(
            (ages <= 0.02) & np.isfinite(values)
        )
        assert kernel.all_finite(values) == bool(np.isfinite(values).all())


def test_measurements_are_brought_forward_as_numpy_would() -> None:
    for _ in range(200):
        y, ages, rates = _values(5), _ages(5), _values(5)
        expected = y + (np.minimum(ages, 0.02) + 0.002) * rates
        np.testing.assert_array_equal(kernel.brought_forward(y, ages, rates, 0.02, 0.002), expected)


def test_the_sigma_limits_and_validity_are_numpys_maximum_and_and() -> None:
    checked_uncertain = 0
    for _ in range(300):
        std, values = np.abs(_values(7)), _values(7)
        floor = RNG.choice(np.array([0.01, 0.5, math.inf]), 7)
        share = RNG.choice(np.array([0.0, 0.015, 0.25]), 7)
        valid = RNG.random(7) < 0.8
        certain = std <= np.maximum(floor, share * np.abs(values))
        out = np.empty(7, dtype=bool)
        every = kernel.limit_validity(std, values, floor, share, valid, out)
        assert every == bool(certain.all())
        np.testing.assert_array_equal(out, valid & certain)
        checked_uncertain += not every
    assert checked_uncertain > 100


def test_new_samples_are_those_younger_than_the_last_held_one() -> None:
    period_s = 0.002
    for _ in range(300):
        last, ages = _ages(4), _ages(4)
        step_s = float(RNG.choice(np.array([0.002, 0.0021, 0.01])))
        held = np.where(np.isfinite(last), last + step_s, math.inf)
        new = ages < held - 0.5 * period_s
        gaps = np.where(new, np.where(np.isfinite(held), held - ages, period_s), math.nan)
        got_new, got_gaps = kernel.new_samples(last, ages, step_s, period_s)
        np.testing.assert_array_equal(got_new, new)
        np.testing.assert_array_equal(got_gaps, gaps)
        for i in range(4):
            one = kernel.sample_gap_s(last[i], ages[i], step_s, period_s)
            assert one == gaps[i] or (math.isnan(one) and math.isnan(gaps[i]))


def test_the_utilised_adhesion_is_each_force_over_its_load() -> None:
    values, std = RNG.normal(0.0, 20.0, 6), np.abs(RNG.normal(0.0, 2.0, 6))
    forces, loads, rel = np.array([2, 4]), np.array([100.0, 120.0]), np.array([0.176, 0.01])
    out = (np.empty(8), np.empty(8))
    kernel.with_adhesion(values, std, forces, loads, rel, out)
    adhesion = np.abs(values[forces]) / loads
    np.testing.assert_array_equal(out[0], np.concatenate((values, adhesion)))
    np.testing.assert_array_equal(
        out[1], np.concatenate((std, np.hypot(std[forces] / loads, adhesion * rel)))
    )


def test_the_consistency_summary_is_what_its_state_gives_in_numpy() -> None:
    """Factor, excess and settled after each of 2,000 updates of three channels, innovations
    that jump, drift and stop: as the equations of :class:`Consistency` read in NumPy."""
    consistency = Consistency(3, UncertaintySettings())
    unsettled = 0
    for k in range(2000):
        innovation = RNG.normal(0.0, 1.0 + 5.0 * (700 < k < 900), 3) + 0.4 * (k > 1500)
        used = RNG.random(3) < 0.9
        consistency.update(innovation, np.full(3, 0.8), used, 0.002)
        state = consistency.state
        factor = max(math.sqrt(float(state[NORMALISED].max())), 1.0)
        beyond = state[RECENT] - EXCESS_MARGIN * state[USUAL]
        offset = np.square(state[MEAN]) - BIAS_MARGIN**2 * state[MEAN_NOISE_SHARE] * state[USUAL]
        excess = np.sqrt(np.maximum(np.maximum(beyond, offset), 0.0))
        limit = np.maximum(state[NORMALISED], SETTLED_NORMALISED_RMS**2)
        settled = bool(np.all(state[RECENT_NORMALISED] <= limit))
        assert consistency.factor == factor
        np.testing.assert_array_equal(state[EXCESS], excess)
        assert consistency.settled == settled
        unsettled += not settled
    assert 0 < unsettled < 2000
