"""A forged sensor channel (a second sender following the real frame's counter, its value
off): the gateway's default observer must stop vouching for what it measures."""

import numpy as np

from railobs.evaluation import run_observer
from railobs.runfile import Measurement
from railobs_sim.evaluate import build_for
from railobs_sim.runner import simulate
from railobs_sim.scenario import load_scenario

FORGED_FROM_S = 14.0
"""Braking, where the wheel's speed is vouched for: in traction the leading wheels work at
their friction's limit, and their speed's sigma carries the friction's uncertainty."""
OFFSET_RADPS = 1.5
"""A wheel 1.5 rad/s (15 cm/s) faster than it turns: within the encoder's range, seven
times its noise."""


def test_a_forged_wheel_channel_clears_that_wheels_valid_flag_at_once() -> None:
    scenario = load_scenario("paper1-case1")
    run = simulate(scenario)
    channels = dict(run.measurements)
    real = channels["omega_lr_radps"]
    forged = np.where(real.time_s >= FORGED_FROM_S, real.value + OFFSET_RADPS, real.value)
    channels["omega_lr_radps"] = Measurement(real.time_s, forged)
    observer = build_for("ekf-pe", scenario, run)
    estimates = run_observer(observer, channels, 0.0, float(run.time_s[-1]))
    wheel = estimates.names.index("omega_lr_radps")
    before = (estimates.time_s > FORGED_FROM_S - 1.0) & (estimates.time_s < FORGED_FROM_S)
    after = estimates.time_s >= FORGED_FROM_S + 0.01
    assert estimates.valid[before, wheel].mean() > 0.8  # vouched for before
    assert not estimates.valid[after, wheel].any()
    roller = estimates.names.index("omega_roller_radps")  # the channels it does not touch
    assert estimates.valid[after, roller].mean() > 0.95
