"""Sudden friction changes under wheels at their limit: how soon ``ekf-mu`` stops calling the
old friction observable (:meth:`railobs.observers.ekf_mu.EkfMu._detect_changes`).

Paper 1's first case on a track of 0.1 (low enough for the friction to be observable from the
speeds alone) whose friction drops to 0.06 and back within 10 ms, twice: once while the wheels
pull, once while they brake at their limit.
"""

from __future__ import annotations

import functools

import numpy as np

from railobs.metrics import truth_of
from railobs.runfile import Run
from railobs_sim.evaluate import EstimateSeries, build_for, score
from railobs_sim.runner import simulate
from railobs_sim.scenario import parse_scenario
from railobs_sim.sweep import _shipped

CHANGES_S = (3.0, 4.2, 11.0, 12.2)
TRACK = {
    "time_s": [0.0, 3.0, 3.01, 4.2, 4.21, 11.0, 11.01, 12.2, 12.21],
    "mu0": [0.1, 0.1, 0.06, 0.06, 0.1, 0.1, 0.06, 0.06, 0.1],
}
LATENCY_BOUND_S = 0.1
"""``T_change``: measured, at most 38 ms over these changes and wheels (92 ms with no change
test)."""


@functools.cache
def _scored() -> tuple[Run, EstimateSeries]:
    document = _shipped("paper1-case1")
    document["track"] = TRACK
    scenario = parse_scenario(document, source="paper1-case1, sudden changes")
    run = simulate(scenario)
    return run, score(build_for("ekf-mu", scenario, run), run)[1]


def _friction(run: Run, estimates: EstimateSeries, wheel: str) -> tuple[np.ndarray, ...]:
    name = f"mu_{wheel}"
    truth = np.interp(estimates.time_s, run.time_s, truth_of(run, name))
    error = np.abs(estimates.column(name) - truth)
    valid = estimates.valid[:, estimates.names.index(name)]
    return error, estimates.std_of(name), valid


def test_a_sudden_change_turns_the_friction_unobservable_within_t_change() -> None:
    """Every wheel whose friction was observable at a change has it flagged not observable
    within ``T_change``."""
    run, estimates = _scored()
    t = estimates.time_s
    checked = 0
    for wheel in run.contact_names:
        _, _, valid = _friction(run, estimates, wheel)
        for change_s in CHANGES_S:
            at = int(np.searchsorted(t, change_s))
            if not valid[at - 1]:
                continue
            off = np.flatnonzero(~valid[at:])
            assert off.size, (wheel, change_s)
            assert t[at + off[0]] - change_s <= LATENCY_BOUND_S, (wheel, change_s)
            checked += 1
    assert checked >= 12  # most of the sixteen (wheel, change) pairs were observable


def test_a_friction_is_wrong_while_flagged_observable_only_before_its_change_is_seen() -> None:
    """Every valid friction more than 3 sigma off lies within ``T_change`` after a change: the
    test holds the friction off until it has re-converged, and nothing else is wrong."""
    run, estimates = _scored()
    t = estimates.time_s
    after_change = np.zeros(t.size, dtype=bool)
    for change_s in CHANGES_S:
        after_change |= (t >= change_s) & (t <= change_s + LATENCY_BOUND_S)
    observed = 0
    for wheel in run.contact_names:
        error, std, valid = _friction(run, estimates, wheel)
        observed += int(valid.sum())
        wrong = valid & (error > 3.0 * std)
        assert not np.any(wrong & ~after_change), (wheel, t[wrong & ~after_change][:5])
    assert observed > 0.3 * 4 * t.size
