"""Build an observer as a scenario's observers are, and score it on a recording.

This is the evaluation library the CLI commands (``railobs eval``, ``tune``, ``report``,
``sweep``), the demo and the tests share. A target is a run file (``.npz``), a scenario
file, a shipped scenario's name (simulated on the fly), or a recorded CAN log (``.log``,
``.asc``, ``.blf``, ``.mf4``), for which a scenario names the rig and the rig's own
sensors are the reference (:mod:`railobs_sim.canlog`). The metrics are those of
:mod:`railobs.metrics`.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from railobs.canbus.mapping import BusMapping
from railobs.evaluation import EstimateSeries, run_observer
from railobs.metrics import Metrics, evaluate
from railobs.observers import Observer, build_observer
from railobs.runfile import Run, load_run
from railobs_sim.canlog import is_log, read_log, reference_run
from railobs_sim.observer_settings import DEFAULT_RATE_HZ, observer_settings
from railobs_sim.runner import simulate
from railobs_sim.scenario import Scenario, load_scenario, parse_scenario


def load_target(
    target: str, scenario_name: str | None = None, mapping: BusMapping | None = None
) -> tuple[Run, Scenario]:
    """The run to evaluate on and its scenario (whose observer plant model and sensors count);
    a CAN log is read through ``mapping`` (the rig's if None)."""
    if is_log(target):
        if scenario_name is None:
            raise ValueError(f"{target}: a CAN log needs --scenario to say which rig recorded it")
        scenario = load_scenario(scenario_name)
        log = read_log(Path(target), scenario.plant.name, mapping)
        return reference_run(log, scenario, target), scenario
    if target.endswith(".npz"):
        recorded = load_run(Path(target))
        source = str(recorded.meta.get("scenario_source", target))
        scenario = parse_scenario(tomllib.loads(str(recorded.meta["scenario_text"])), source=source)
        return recorded, scenario
    scenario = load_scenario(target)
    return simulate(scenario, progress=True), scenario


def build_for(
    observer: str,
    scenario: Scenario,
    recorded: Run,
    tuning: Any = None,
    rate_hz: float = DEFAULT_RATE_HZ,
) -> Observer:
    """Observer ``observer`` as the scenario's observers are: its model, beliefs and lag."""
    return build_observer(
        observer,
        scenario.observer_plant,
        settings=observer_settings(scenario, rate_hz),
        tuning=tuning,
        initial_speed_mps=float(recorded.meta["observer_initial_speed_mps"]),
        initial_mu0=float(recorded.meta["observer_initial_mu0"]),
    )


def score(observer: Observer, recorded: Run) -> tuple[Metrics, EstimateSeries]:
    """Run ``observer`` over the whole recording and score it against its truth."""
    estimates = run_observer(observer, recorded.measurements, 0.0, float(recorded.time_s[-1]))
    return evaluate(recorded, estimates, observer.name), estimates
