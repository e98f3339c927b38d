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

That is the sweep the observers were designed against (:data:`DESIGN`). The wide sweep
(:data:`WIDE`, ``railobs sweep --wide``) goes past it, each change untold to the observers:
the encoders' noise x0.5-x5; a drop of friction that sets in and lifts over 0.01-1 s instead
of a fixed time; the wheels' radius (one for all) off the model's by up to +-1 % (worn or
turned wheels);
under the running gear one wheel's friction up to 0.2 below the others'; the locomotive's
mass +-25 % with its drops down to 0.03; the wheelset's stops from up to 250 km/h.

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
from railobs.plants import load_plant
from railobs.units import KMH_PER_MPS
from railobs_sim.controllers import wheel_radius_m
from railobs_sim.evaluate import build_for, score
from railobs_sim.reference import IntegrationError, integration_error
from railobs_sim.runner import simulate
from railobs_sim.scenario import parse_scenario, resolve

Document = dict[str, Any]
SIDE_MU_FLOOR = 0.05
"""The lowest friction a side's offset may make (``mu0`` must stay above 0)."""


@dataclass(frozen=True)
class Ranges:
    """How far a sweep's variations go."""

    label: str
    noise_factor: tuple[float, float]
    transition_s: tuple[float, float] | None
    """How long a drop of friction takes to set in and to lift (None: each plant's fixed time)."""
    radius_error: float
    """Each wheel's radius within ``+-`` this share of the model's, untold (0: the model's)."""
    one_wheel_drop: float
    """Under the running gear, one wheel's friction up to this below the others' (0: none)."""
    mass_factor: tuple[float, float]
    locomotive_lowest_mu: float
    wheelset_top_kmh: float


DESIGN = Ranges("design", (0.5, 3.0), None, 0.0, 0.0, (0.8, 1.2), 0.04, 200.0)
"""The ranges the observers were built and tuned against."""
WIDE = Ranges("wide", (0.5, 5.0), (0.01, 1.0), 0.01, 0.2, (0.75, 1.25), 0.03, 250.0)
"""Past them, everything the observers are not told."""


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
    transition_s: float | tuple[float, float],
) -> tuple[list[float], list[float], dict[str, float | str]]:
    """``time_s, mu0`` of a constant, dropping or ramping track, and what was chosen; a drop
    sets in and lifts over ``transition_s`` (drawn from it where it is a range)."""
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
    chosen: dict[str, float | str] = {
        "track": kind,
        "drop_to": low,
        "drop_s": length,
        "drop_at_s": start,
    }
    if not isinstance(transition_s, float):  # at most half the drop: it reaches its low
        transition_s = min(float(rng.uniform(*transition_s)), 0.5 * length)
        chosen["drop_transition_s"] = transition_s
    times = [0.0, start, start + transition_s, end, end + transition_s]
    return times, [level, level, low, low, level], chosen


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
    rng: np.random.Generator,
    document: Document,
    level: float,
    parameters: dict[str, Any],
    ranges: Ranges,
) -> None:
    belief_offset = float(rng.uniform(-0.1, 0.1))
    initial = document["track"]["mu0"][0]
    document.setdefault("observer", {})["initial_mu0"] = min(max(initial + belief_offset, 0.03), 1)
    noise = float(rng.uniform(*ranges.noise_factor))
    _scale_noise(document, noise)
    parameters.update(mu_level=level, belief_offset=belief_offset, noise_factor=noise)
    if ranges.radius_error > 0:
        plant = str(document["scenario"]["plant"])
        radius = float(rng.uniform(1.0 - ranges.radius_error, 1.0 + ranges.radius_error))
        _untold(document, "wheel_radius_m", wheel_radius_m(load_plant(plant)), radius)
        parameters["radius_factor"] = radius


def _transition(ranges: Ranges, fixed_s: float) -> float | tuple[float, float]:
    return fixed_s if ranges.transition_s is None else ranges.transition_s


def _running_gear(rng: np.random.Generator, ranges: Ranges) -> tuple[str, Document, dict[str, Any]]:
    document = _shipped("paper1-case1")
    duration = float(document["scenario"]["duration_s"])
    level = float(rng.uniform(0.1, 0.4))
    times, mu, parameters = _friction_profile(
        rng, duration, level, (0.1, 0.25), 10.0, _transition(ranges, 0.05)
    )
    document["track"] = {"time_s": times, "mu0": mu}
    load = float(rng.uniform(0.85, 1.15))
    _untold(document, "normal_force_n", 85.0, load)
    parameters["load_factor"] = load
    _common(rng, document, level, parameters, ranges)
    lowest = min(mu)
    side = max(float(rng.uniform(-0.1, 0.1)), SIDE_MU_FLOOR - lowest)
    offset = {"ll": side, "tl": side}
    parameters["left_side_offset"] = side
    if ranges.one_wheel_drop > 0:
        wheel = str(rng.choice(["lr", "ll", "tr", "tl"]))
        own = offset.get(wheel, 0.0)
        below = max(-float(rng.uniform(0.0, ranges.one_wheel_drop)), SIDE_MU_FLOOR - lowest - own)
        offset[wheel] = own + below
        parameters.update(low_wheel=wheel, low_wheel_offset=below)
    document["track"]["offset"] = offset
    return "paper1-case1", document, parameters


def _braked_wheelset(
    rng: np.random.Generator, ranges: Ranges
) -> tuple[str, Document, dict[str, Any]]:
    wet = bool(rng.random() < 0.5)
    base = "paper2-wet-120" if wet else "paper2-dry-120"
    document = _shipped(base)
    speed_kmh = float(rng.uniform(60.0, ranges.wheelset_top_kmh))
    document["initial"]["speed_mps"] = speed_kmh / KMH_PER_MPS
    document["scenario"]["duration_s"] = 240.0
    level = float(rng.uniform(0.1, 0.3) if wet else rng.uniform(0.3, 0.45))
    times, mu, parameters = _friction_profile(
        rng, 40.0, level, (0.1, 0.25), 10.0, _transition(ranges, 0.2)
    )
    document["track"] = {"time_s": times, "mu0": mu}
    load = float(rng.uniform(0.85, 1.15))
    _untold(document, "wheel_load_n", 39240.0, load)
    parameters.update(rail="wet" if wet else "dry", speed_kmh=speed_kmh, load_factor=load)
    _common(rng, document, level, parameters, ranges)
    return base, document, parameters


def _locomotive(rng: np.random.Generator, ranges: Ranges) -> tuple[str, Document, dict[str, Any]]:
    braking = bool(rng.random() < 0.5)
    base = "paper3-case2" if braking else "paper3-case1"
    document = _shipped(base)
    duration = float(document["scenario"]["duration_s"])
    if braking:
        speed_kmh = float(rng.uniform(40.0, 80.0))
        document["initial"]["speed_mps"] = speed_kmh / KMH_PER_MPS
    level = float(rng.uniform(0.15, 0.4))
    active_s = 20.0 if braking else duration
    times, mu, parameters = _friction_profile(
        rng, active_s, level, (ranges.locomotive_lowest_mu, 0.15), 20.0, _transition(ranges, 0.2)
    )
    document["track"] = {"time_s": times, "mu0": mu}
    mass = float(rng.uniform(*ranges.mass_factor))
    _untold(document, "mass_kg", 72000.0, mass)
    parameters.update(manoeuvre="braking" if braking else "traction", mass_factor=mass)
    if braking:
        parameters["speed_kmh"] = speed_kmh
    _common(rng, document, level, parameters, ranges)
    return base, document, parameters


Vary = Callable[[np.random.Generator, Ranges], tuple[str, Document, dict[str, Any]]]
VARY: Mapping[str, Vary] = {
    "running-gear": _running_gear,
    "braked-wheelset": _braked_wheelset,
    "locomotive": _locomotive,
}


def variations(plant: str, cases: int, seed: int, ranges: Ranges = DESIGN) -> list[Variation]:
    """``cases`` seeded variations of ``plant``'s shipped cases within ``ranges`` (the same
    seed and ranges, the same cases)."""
    out = []
    for case in range(cases):
        stream = [seed, case, sorted(VARY).index(plant)]
        rng = np.random.default_rng(stream if ranges is DESIGN else [*stream, 1])
        base, document, parameters = VARY[plant](rng, ranges)
        document = copy.deepcopy(document)
        name = f"sweep-{plant}-{case}" if ranges is DESIGN else f"{ranges.label}-{plant}-{case}"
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
