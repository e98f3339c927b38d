"""Run an observer over a run file or a scenario and score it against the truth.

    railobs eval TARGET --observer NAME [--scenario S] [--tuning FILE] [--rate HZ] [--json]
                 [--plot FILE.png]

TARGET is a run file (``.npz``), a scenario file, a shipped scenario's name
(simulated on the fly), or a recorded CAN log (``.log``, ``.asc``, ``.blf``, ``.mf4``),
for which ``--scenario`` names the rig (its plant model, sensors and the
observer's beliefs) and the rig's own sensors are the reference
(:mod:`railobs_sim.canlog`). The metrics are those of :mod:`railobs.metrics`.
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from pathlib import Path
from typing import Any

from railobs.canbus.mapping import BusMapping, load_mapping
from railobs.config import ConfigError, build
from railobs.evaluation import EstimateSeries, run_observer
from railobs.exit_status import EXIT_BAD_INPUT
from railobs.metrics import Metrics, evaluate
from railobs.observers import (
    OBSERVERS,
    Observer,
    ObserverSettings,
    build_observer,
    load_tuned_file,
)
from railobs.runfile import Run, RunFileError, load_run
from railobs_sim.canlog import is_log, read_log, reference_run
from railobs_sim.runner import simulate
from railobs_sim.scenario import Scenario, load_scenario, parse_scenario


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", help="run file (.npz), scenario file or shipped scenario name")
    parser.add_argument("--observer", required=True, choices=sorted(OBSERVERS))
    parser.add_argument("--scenario", help="for a CAN log: the scenario that describes the rig")
    parser.add_argument("--mapping", type=Path, help="for a CAN log: its bus's mapping file")
    parser.add_argument("--tuning", type=Path, help="a tuned file (railobs tune) for the observer")
    parser.add_argument("--rate", type=float, default=500.0, help="observer rate, Hz (100-2000)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", type=Path, help="draw estimates against the truth (.png)")


def run(args: argparse.Namespace) -> int:
    try:
        mapping = None if args.mapping is None else load_mapping(args.mapping)
        recorded, scenario = load_target(args.target, args.scenario, mapping)
        tuning = None
        if args.tuning is not None:
            tuned_for, tuning = load_tuned_file(args.tuning)
            if tuned_for != args.observer:
                raise ConfigError(
                    str(args.tuning), "observer", f"tuned for {tuned_for!r}, not {args.observer!r}"
                )
        observer = build_observer(
            args.observer,
            scenario.observer_plant,
            settings=observer_settings(scenario, args.rate),
            tuning=tuning,
            initial_speed_mps=float(recorded.meta["observer_initial_speed_mps"]),
            initial_mu0=float(recorded.meta["observer_initial_mu0"]),
        )
    except (RunFileError, ValueError) as error:
        print(f"railobs eval: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if "log_frames" in recorded.meta:
        frames = recorded.meta["log_frames"]
        rejected = ", ".join(f"{reason} {n}" for reason, n in sorted(frames["rejected"].items()))
        print(
            f"railobs eval: {args.target}: {frames['received']} frames, {frames['used']} used, "
            f"{frames['ignored']} of other nodes, rejected: {rejected or 'none'}",
            file=sys.stderr,
        )
    metrics, estimates = score(observer, recorded)
    if args.json:
        print(json.dumps(metrics.as_dict()))
    else:
        for key, value in metrics.as_dict().items():
            shown = (
                "-" if value is None else (f"{value:.4g}" if isinstance(value, float) else value)
            )
            print(f"{key:28s} {shown}")
    if args.plot is not None:
        from railobs_sim.plot import plot_estimates

        plot_estimates(recorded, estimates, args.plot)
    return 0 if metrics.finite else 1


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


def observer_settings(scenario: Scenario, rate_hz: float = 500.0) -> ObserverSettings:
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


def build_for(observer: str, scenario: Scenario, recorded: Run, tuning: Any = None) -> Observer:
    """Observer ``observer`` as the scenario's observers are: its model, beliefs and lag."""
    return build_observer(
        observer,
        scenario.observer_plant,
        settings=observer_settings(scenario),
        tuning=tuning,
        initial_speed_mps=float(recorded.meta["observer_initial_speed_mps"]),
        initial_mu0=float(recorded.meta["observer_initial_mu0"]),
    )


def score(observer: Observer, recorded: Run) -> tuple[Metrics, EstimateSeries]:
    """Run ``observer`` over the whole recording and score it against its truth."""
    estimates = run_observer(observer, recorded.measurements, 0.0, float(recorded.time_s[-1]))
    return evaluate(recorded, estimates, observer.name), estimates
