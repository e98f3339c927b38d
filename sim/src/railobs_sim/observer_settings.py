"""How an observer runs on a scenario's sensors: offline, in the simulator's loop, live."""

from __future__ import annotations

from railobs.config import build
from railobs.observers import ObserverSettings
from railobs_sim.scenario import Scenario

DEFAULT_RATE_HZ = 500.0


def observer_settings(scenario: Scenario, rate_hz: float = DEFAULT_RATE_HZ) -> ObserverSettings:
    """The observer's settings for a scenario: its rate, its encoders' lag (half a window) and
    its friction belief.

    One lag serves every speed channel: the mean over the encoders the plant has (a
    locomotive has no reference encoder).
    """
    sensors = scenario.settings.sensors
    windows = [sensors.wheel_encoder.window_s]
    if scenario.plant.channels.reference_states:
        windows.append(sensors.reference_encoder.window_s)
    lag = 0.5 * sum(windows) / len(windows)
    table = {
        "rate_hz": rate_hz,
        "measurement_lag_s": lag,
        "belief_mu0": scenario.observer_belief_mu0(),
    }
    return build(ObserverSettings, table, source="--rate")
