"""The tuner: it improves the worst case, keeps each gain's sign, stays near the defaults."""

import numpy as np

from railobs.observers.wheelset import PePiTuning
from railobs.tuning import RANGE_DECADES, render_tuned_file, tune
from railobs_sim.evaluate import build_for
from railobs_sim.runner import simulate
from railobs_sim.scenario import load_scenario


def test_tuning_pe_pi_on_a_braking() -> None:
    scenario = load_scenario("paper2-dry-80")
    recorded = simulate(scenario)
    start = PePiTuning()
    result = tune(
        start,
        [recorded],
        lambda tuning, run: build_for("pe-pi", scenario, run, tuning),
        max_evaluations=12,
    )
    assert result.objective <= result.initial_objective
    assert result.evaluations <= 13
    for name in PePiTuning.TUNED:
        before, after = np.array(getattr(start, name)), np.array(getattr(result.tuning, name))
        assert np.all(np.sign(after) == np.sign(before))
        assert np.all(np.abs(np.log10(np.abs(after / before))) <= RANGE_DECADES + 1e-9)
    text = render_tuned_file("pe-pi", result, ["paper2-dry-80"])
    assert 'observer = "pe-pi"' in text and "wheel_rail_gains = [" in text
