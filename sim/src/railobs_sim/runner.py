"""The offline simulator: a scenario in, a run (truth, inputs, measurements) out.

The plant is integrated with the L-stable ROS2 method at the scenario's
``step_s``; the commands are computed at the controller period and held;
the track friction is taken at each step's midpoint (:mod:`railobs_sim.stepper`).
The truth is then put on the uniform output grid (states interpolated linearly, inputs held) and
the sensor models sample it.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

import railobs
from railobs.arrays import FloatArray
from railobs.plants.channels import sensors_of
from railobs.runfile import Run
from railobs_sim.controllers import Reference
from railobs_sim.scenario import Scenario
from railobs_sim.sensors import Truth, measure
from railobs_sim.speed_reference import build_reference
from railobs_sim.stepper import PlantStepper

PROGRESS_DELAY_S = 2.0
PROGRESS_EVERY_STEPS = 1000
PROGRESS_FORMAT = (
    "{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f}{unit} [{elapsed}<{remaining}]"
)


@dataclass
class _StepRecord:
    time_s: list[float]
    state: list[FloatArray]
    input: list[FloatArray]
    distance_m: list[float]
    parts: int = 0
    """The parts ROS2 split the steps into (more than the steps where it halved some)."""


def simulate(scenario: Scenario, *, progress: bool = False) -> Run:
    """Run ``scenario``; ``progress`` shows a bar on runs that take longer than a few seconds."""
    return simulate_in_loop(scenario, progress=progress)[0]


def simulate_in_loop(scenario: Scenario, *, progress: bool = False) -> tuple[Run, Reference]:
    """Run ``scenario`` with its controllers on the reference it names (``[command.reference]``);
    returns the run and that reference (an estimated one holds every estimate it acted on)."""
    settings = scenario.settings
    stepper = PlantStepper(scenario)
    reference = build_reference(scenario, stepper)
    stepper.demand_source.reference = reference
    steps = max(1, round(settings.scenario.duration_s / stepper.step_s))
    record = _StepRecord([], [], [], [])
    bar = tqdm(
        total=round(settings.scenario.duration_s, 3),
        desc=scenario.name,
        unit=" simulated s",
        bar_format=PROGRESS_FORMAT,
        delay=PROGRESS_DELAY_S,
        disable=not (progress and sys.stderr.isatty()),
        file=sys.stderr,
        leave=False,
    )
    with bar:
        for n in range(steps):
            record.time_s.append(stepper.t_s)
            record.state.append(stepper.x)
            record.distance_m.append(stepper.distance_m)
            stepper.step()
            record.input.append(stepper.last_step_input)
            if n % PROGRESS_EVERY_STEPS == PROGRESS_EVERY_STEPS - 1:
                bar.update(PROGRESS_EVERY_STEPS * stepper.step_s)
            if stepper.standstill():
                break
        record.time_s.append(stepper.t_s)
        record.state.append(stepper.x)
        record.distance_m.append(stepper.distance_m)
        record.input.append(stepper.applied_input())
    record.parts = stepper.parts
    return _to_run(scenario, record), reference


def _to_run(scenario: Scenario, record: _StepRecord) -> Run:
    settings = scenario.settings
    plant = scenario.plant
    step_time = np.asarray(record.time_s)
    step_state = np.asarray(record.state)
    step_input = np.asarray(record.input)

    period = 1.0 / settings.simulation.output_rate_hz
    time_s = period * np.arange(int(np.floor(step_time[-1] / period + 1e-9)) + 1, dtype=np.float64)
    state = np.column_stack(
        [np.interp(time_s, step_time, step_state[:, i]) for i in range(step_state.shape[1])]
    )
    held = np.clip(np.searchsorted(step_time, time_s + 1e-12, side="right") - 1, 0, None)
    inputs = step_input[held]
    distance_m = np.interp(time_s, step_time, np.asarray(record.distance_m))
    mu0 = scenario.track.sample(time_s, distance_m)
    creep = plant.creep_force_n(state, mu0)
    normal = plant.normal_force_n(state, mu0)

    truth = Truth(
        time_s,
        state,
        plant.state_names,
        inputs,
        plant.input_names,
        creep,
        normal,
        plant.contact_names,
        plant.grade_pull_mps2(state),
    )
    rng = np.random.default_rng(settings.scenario.seed)
    sensor_truth: dict[str, FloatArray] = {}
    measurements = measure(truth, sensors_of(plant), settings.sensors, rng, sensor_truth)
    meta = {
        "scenario": scenario.name,
        "description": settings.scenario.description,
        "plant": plant.name,
        "seed": settings.scenario.seed,
        "step_s": settings.simulation.step_s,
        "integration_parts": record.parts,
        "output_rate_hz": settings.simulation.output_rate_hz,
        "observer_initial_speed_mps": scenario.observer_initial_speed_mps(),
        "observer_initial_mu0": scenario.observer_initial_mu0(),
        "scenario_source": scenario.source,
        "scenario_text": scenario.text,
        "railobs_version": railobs.__version__,
    }
    return Run(
        meta=meta,
        time_s=time_s,
        state=state,
        state_names=plant.state_names,
        input=inputs,
        input_names=plant.input_names,
        contact_names=plant.contact_names,
        mu0=mu0,
        creep_force_n=creep,
        normal_force_n=normal,
        reference_speed_mps=plant.reference_speed_mps(state),
        wheel_speed_mps=plant.wheel_speed_mps(state),
        true_corrections={
            **plant.true_corrections(state, scenario.observer_plant),
            **sensor_truth,
        },
        measurements=measurements,
    )
