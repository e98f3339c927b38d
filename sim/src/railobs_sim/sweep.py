"""The robustness sweep: every observer on seeded variations of the shipped cases.

A variation starts from a shipped scenario and changes what a vehicle meets
and what its observers are not told (each a source of model error):

- the track's friction level, 0.1-0.4 (the wheelset's wet set 0.1-0.3, dry 0.3-0.45),
  constant, with a drop to 0.1-0.25 (0.04-0.15 under the locomotive) lasting
  0.5-10 s (up to 20 s under the locomotive) at any time of the run (traction,
  coasting or braking), or a ramp of up to +-0.15 over the run;
- the observers' friction belief off the track's initial friction by up to +-0.1;
- the wheel load +-15 % (running gear, wheelset) or the train's mass +-20 %
  (locomotive), in the plant only: the observers keep the nominal value;
- the encoders' noise x0.5-x3;
- under the running gear, one side's friction (the left wheels') off the other's by up to
  +-0.1 (``[track.offset]``; within what keeps every ``mu0`` above 0.05);
- stop brakings of the wheelset from 60-200 km/h, of the locomotive from 40-80 km/h
  (its top speed).

The sweep runs each variation through the simulator and every observer of its
plant (:func:`run_case`), on as many processes as asked, and summarises each
metric per observer over the cases (:func:`spread`). Asked, it also checks each
variation's truth, the fixed-step simulator's run, against SciPy's Radau on the same
inputs (:func:`railobs_sim.reference.integration_error`).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import tomllib
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from railobs.metrics import Metrics
from railobs.observers import OBSERVERS
from railobs.units import KMH_PER_MPS
from railobs_sim.evaluate import build_for, score
from railobs_sim.reference import IntegrationError, integration_error
from railobs_sim.runner import simulate
from railobs_sim.scenario import parse_scenario, resolve

Document = dict[str, Any]
SIDE_MU_FLOOR = 0.05
"""The lowest friction a side's offset may make (``mu0`` must stay above 0)."""


@dataclass(frozen=True)
class Variation:
    """One case of the sweep: a shipped scenario, changed."""

    plant: str
    case: int
    base: str
    parameters: dict[str, float | str]
    """What was varied, by name (for the report's table and figure)."""
    document: Document
    """The scenario document, ready for :func:`railobs_sim.scenario.parse_scenario`."""


def _shipped(name: str) -> Document:
    with resolve(name).open("rb") as file:
        return tomllib.load(file)


def _friction_profile(
    rng: np.random.Generator,
    duration_s: float,
    level: float,
    drop_range: tuple[float, float],
    longest_drop_s: float,
    transition_s: float,
) -> tuple[list[float], list[float], dict[str, float | str]]:
    """``time_s, mu0`` of a constant, dropping or ramping track, and what was chosen."""
    kind = str(rng.choice(["constant", "drop", "ramp"]))
    if kind == "constant":
        return [0.0], [level], {"track": kind}
    if kind == "ramp":
        change = float(rng.uniform(-0.15, 0.15))
        end = min(max(level + change, 0.05), 1.0)
        return [0.0, duration_s], [level, end], {"track": kind, "ramp": end - level}
    low = min(float(rng.uniform(*drop_range)), 0.7 * level)
    length = float(rng.uniform(0.5, longest_drop_s))
    start = float(rng.uniform(0.5, max(duration_s - length - 1.0, 0.6)))
    end = start + length
    times = [0.0, start, start + transition_s, end, end + transition_s]
    return (
        times,
        [level, level, low, low, level],
        {
            "track": kind,
            "drop_to": low,
            "drop_s": length,
            "drop_at_s": start,
        },
    )


def _scale_noise(document: Document, factor: float) -> None:
    for name in ("wheel_encoder", "reference_encoder"):
        sensor = document.get("sensors", {}).get(name)
        if sensor is not None:
            sensor["noise_radps"] = sensor["noise_radps"] * factor


def _untold(document: Document, key: str, nominal: float, factor: float) -> None:
    """The plant's ``key`` is ``factor`` times ``nominal``; the observers believe ``nominal``."""
    document.setdefault("plant", {})[key] = nominal * factor
    observer = document.setdefault("observer", {})
    observer.setdefault("model", {})[key] = nominal


def _common(
    rng: np.random.Generator, document: Document, level: float, parameters: dict[str, Any]
) -> None:
    belief_offset = float(rng.uniform(-0.1, 0.1))
    initial = document["track"]["mu0"][0]
    document.setdefault("observer", {})["initial_mu0"] = min(max(initial + belief_offset, 0.03), 1)
    noise = float(rng.uniform(0.5, 3.0))
    _scale_noise(document, noise)
    parameters.update(mu_level=level, belief_offset=belief_offset, noise_factor=noise)


def _running_gear(rng: np.random.Generator) -> tuple[str, Document, dict[str, Any]]:
    document = _shipped("paper1-case1")
    duration = float(document["scenario"]["duration_s"])
    level = float(rng.uniform(0.1, 0.4))
    times, mu, parameters = _friction_profile(rng, duration, level, (0.1, 0.25), 10.0, 0.05)
    document["track"] = {"time_s": times, "mu0": mu}
    load = float(rng.uniform(0.85, 1.15))
    _untold(document, "normal_force_n", 85.0, load)
    parameters["load_factor"] = load
    _common(rng, document, level, parameters)
    lowest = min(mu)
    side = max(float(rng.uniform(-0.1, 0.1)), SIDE_MU_FLOOR - lowest)
    document["track"]["offset"] = {"ll": side, "tl": side}
    parameters["left_side_offset"] = side
    return "paper1-case1", document, parameters


def _braked_wheelset(rng: np.random.Generator) -> tuple[str, Document, dict[str, Any]]:
    wet = bool(rng.random() < 0.5)
    base = "paper2-wet-120" if wet else "paper2-dry-120"
    document = _shipped(base)
    speed_kmh = float(rng.uniform(60.0, 200.0))
    document["initial"]["speed_mps"] = speed_kmh / KMH_PER_MPS
    document["scenario"]["duration_s"] = 240.0
    level = float(rng.uniform(0.1, 0.3) if wet else rng.uniform(0.3, 0.45))
    times, mu, parameters = _friction_profile(rng, 40.0, level, (0.1, 0.25), 10.0, 0.2)
    document["track"] = {"time_s": times, "mu0": mu}
    load = float(rng.uniform(0.85, 1.15))
    _untold(document, "wheel_load_n", 39240.0, load)
    parameters.update(rail="wet" if wet else "dry", speed_kmh=speed_kmh, load_factor=load)
    _common(rng, document, level, parameters)
    return base, document, parameters


def _locomotive(rng: np.random.Generator) -> tuple[str, Document, dict[str, Any]]:
    braking = bool(rng.random() < 0.5)
    base = "paper3-case2" if braking else "paper3-case1"
    document = _shipped(base)
    duration = float(document["scenario"]["duration_s"])
    if braking:
        speed_kmh = float(rng.uniform(40.0, 80.0))
        document["initial"]["speed_mps"] = speed_kmh / KMH_PER_MPS
    level = float(rng.uniform(0.15, 0.4))
    active_s = 20.0 if braking else duration
    times, mu, parameters = _friction_profile(rng, active_s, level, (0.04, 0.15), 20.0, 0.2)
    document["track"] = {"time_s": times, "mu0": mu}
    mass = float(rng.uniform(0.8, 1.2))
    _untold(document, "mass_kg", 72000.0, mass)
    parameters.update(manoeuvre="braking" if braking else "traction", mass_factor=mass)
    if braking:
        parameters["speed_kmh"] = speed_kmh
    _common(rng, document, level, parameters)
    return base, document, parameters


VARY: Mapping[str, Callable[[np.random.Generator], tuple[str, Document, dict[str, Any]]]] = {
    "running-gear": _running_gear,
    "braked-wheelset": _braked_wheelset,
    "locomotive": _locomotive,
}


def variations(plant: str, cases: int, seed: int) -> list[Variation]:
    """``cases`` seeded variations of ``plant``'s shipped cases (the same seed, the same cases)."""
    out = []
    for case in range(cases):
        rng = np.random.default_rng([seed, case, sorted(VARY).index(plant)])
        base, document, parameters = VARY[plant](rng)
        document = copy.deepcopy(document)
        name = f"sweep-{plant}-{case}"
        document["scenario"].update(name=name, seed=int(rng.integers(1 << 31)))
        out.append(Variation(plant, case, base, parameters, document))
    return out


@dataclass(frozen=True)
class CaseResult:
    variation: Variation
    metrics: dict[str, dict[str, Any]]
    """Per observer, :meth:`railobs.metrics.Metrics.as_dict`."""
    integration: IntegrationError | None = None
    """The truth against Radau, when asked for."""


def observers_of(plant: str) -> list[str]:
    return [name for name, kind in OBSERVERS.items() if plant in kind.plants]


UNEQUIPPED = " (no load cells)"
"""The label of an observer scored a second time on a case without its optional inputs
(:attr:`railobs.observers.base.Observer.optional_input_names`: ekf-mu's wheel loads), as a
vehicle without those sensors would run it."""


def labels_of(results: Iterable[CaseResult]) -> list[str]:
    """Every observer label the results score, in their order."""
    labels: dict[str, None] = {}
    for result in results:
        labels.update(dict.fromkeys(result.metrics))
    return list(labels)


def run_case(variation: Variation, *, against_radau: bool = False) -> CaseResult:
    """Simulate one variation and score every observer of its plant on it (one with optional
    inputs also without them, as :data:`UNEQUIPPED`); with ``against_radau``, check the
    simulated truth against Radau too."""
    scenario = parse_scenario(variation.document, source=variation.document["scenario"]["name"])
    run = simulate(scenario)
    results: dict[str, dict[str, Any]] = {}
    for observer in observers_of(variation.plant):
        built = build_for(observer, scenario, run)
        metrics: Metrics = score(built, run)[0]
        results[observer] = metrics.as_dict()
        optional = built.optional_input_names
        if optional:
            kept = {k: v for k, v in run.measurements.items() if k not in optional}
            unequipped = dataclasses.replace(run, measurements=kept)
            metrics = score(build_for(observer, scenario, unequipped), unequipped)[0]
            results[observer + UNEQUIPPED] = metrics.as_dict()
    integration = integration_error(scenario, run) if against_radau else None
    return CaseResult(variation, results, integration)


def run_sweep(
    variations_to_run: Iterable[Variation], jobs: int, *, against_radau: bool = False
) -> list[CaseResult]:
    """Every variation, on ``jobs`` processes (1: in this one), in the given order."""
    cases = list(variations_to_run)
    one = functools.partial(run_case, against_radau=against_radau)
    if jobs <= 1:
        return [one(v) for v in cases]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(one, cases))


@dataclass(frozen=True)
class Spread3:
    """The worst, 95th percentile and median of a metric over the cases."""

    worst: float
    p95: float
    median: float
    cases: int


SMALLER_IS_WORSE = ("coverage",)
"""Metrics whose worst case is the smallest."""


def spread(values: Iterable[float | None], *, smaller_is_worse: bool = False) -> Spread3 | None:
    finite = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if finite.size == 0:
        return None
    if smaller_is_worse:
        return Spread3(
            float(finite.min()),
            float(np.percentile(finite, 5)),
            float(np.median(finite)),
            finite.size,
        )
    return Spread3(
        float(finite.max()), float(np.percentile(finite, 95)), float(np.median(finite)), finite.size
    )


def metric_values(results: list[CaseResult], observer: str, metric: str) -> list[float | None]:
    """One scalar metric's value per case; a per-estimate metric (``coverage`` etc.) as
    ``metric:estimate``."""
    key, _, estimate = metric.partition(":")
    values: list[float | None] = []
    for result in results:
        entry = result.metrics.get(observer, {}).get(key)
        values.append(entry.get(estimate) if isinstance(entry, dict) else entry)
    return values
