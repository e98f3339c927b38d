"""Wheels whose radius the model does not know: learnt while they roll freely, and the
estimates they feed honest until then (:mod:`railobs.observers.radius`)."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import pytest

from railobs.metrics import Metrics
from railobs.plants import load_plant
from railobs_sim.controllers import wheel_radius_m
from railobs_sim.evaluate import EstimateSeries, build_for, score
from railobs_sim.runner import simulate
from railobs_sim.scenario import parse_scenario
from railobs_sim.sweep import _shipped, _untold

RADIUS_LIMIT = 1e-3
"""Within 0.1 % of the true radius once learnt."""


@dataclass(frozen=True)
class Worn:
    scenario: str
    observer: str
    radius_factor: float
    wheels: tuple[str, ...]


CASES = (
    Worn("paper1-case2", "ekf-mu", 0.992, ("lr", "ll", "tr", "tl")),
    Worn("paper2-wet-80", "disturbance-kf", 1.008, ("wheelset",)),
)


@functools.cache
def _scored(case: Worn) -> tuple[Metrics, EstimateSeries, tuple[str, ...]]:
    document = _shipped(case.scenario)
    plant = str(document["scenario"]["plant"])
    nominal_m = wheel_radius_m(load_plant(plant))
    _untold(document, "wheel_radius_m", nominal_m, case.radius_factor)
    scenario = parse_scenario(document, source=case.scenario)
    run = simulate(scenario)
    observer = build_for(case.observer, scenario, run)
    metrics, estimates = score(observer, run)
    return metrics, estimates, observer.estimate_names


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c.scenario}-{c.observer}")
def test_a_worn_wheels_radius_is_learnt_and_flagged_until_it_is(case: Worn) -> None:
    """Each wheel's correction: flagged not learnt at the start, learnt within the run to
    0.1 % of the truth, and never beyond 3 sigma while flagged learnt."""
    metrics, estimates, names = _scored(case)
    truth = case.radius_factor - 1.0
    for wheel in case.wheels:
        name = f"radius_correction_{wheel}"
        i = names.index(name)
        valid = estimates.valid[:, i]
        assert not valid[0] and valid[-1], name
        assert abs(estimates.values[-1, i] - truth) < RADIUS_LIMIT, name
        assert np.all(np.abs(estimates.values[valid, i] - truth) < RADIUS_LIMIT), name
        assert metrics.valid_beyond_3sigma[name] == 0.0, name


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c.scenario}-{c.observer}")
def test_speeds_from_a_worn_wheel_are_held_to_their_sigma(case: Worn) -> None:
    """The reference speed and the wheels' speeds: +-2 sigma covers the truth on at least
    90 % of the ticks (before the radius was learnt, 0.8 % of speed was beyond 3 sigma)."""
    metrics, _, names = _scored(case)
    speeds = [n for n in names if n.endswith(("_radps", "_mps"))]
    assert speeds
    for name in speeds:
        assert metrics.coverage[name] >= 0.9, name
