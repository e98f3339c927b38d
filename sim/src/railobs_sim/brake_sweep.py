"""The brake-test sweep: seeded variations of a low-adhesion stop, each on every reference.

A variation starts from ``brake-test-soap-80`` and draws, with default settings
everywhere else:

- a treated stretch of friction 0.03-0.10 beginning 0-60 m after the brake is applied
  and 50-600 m long (so that the stop meets it), on a rail whose clean friction is
  0.25-0.35;
- a start at 40-80 km/h;
- the train's mass +-20 %, untold (the observers keep the nominal);
- an accelerometer (half the cases) with its bias within +-0.05 m/s^2, a Doppler radar
  (half the cases, drawn apart);
- a grade within +-20 per mille where the test begins, changing linearly to another within
  +-20 per mille 50-400 m on, untold.

Each variation runs :func:`railobs_sim.brake_test.brake_test`: the stop on ``truth``,
``estimates`` and ``fastest-axle``.
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from railobs.units import KMH_PER_MPS
from railobs_sim.brake_test import brake_test
from railobs_sim.scenario import parse_scenario, resolve
from railobs_sim.sweep import Document, Variation

BASE = "brake-test-soap-80"
STREAM = 0xB7
"""The brake sweep's own random stream, apart from every plant's in :mod:`.sweep`."""
NOMINAL_MASS_KG = 72000.0
COASTING_S = 2.0
"""The base test coasts this long at speed before its brake is applied."""


@dataclass(frozen=True)
class BrakeCase:
    variation: Variation
    results: dict[str, dict[str, Any]]
    """Per reference, :class:`railobs_sim.brake_test.BrakeResult` as a dict."""


def brake_variations(cases: int, seed: int) -> list[Variation]:
    """``cases`` seeded variations of the brake test (the same seed, the same cases)."""
    with resolve(BASE).open("rb") as file:
        base = tomllib.load(file)
    out = []
    for case in range(cases):
        rng = np.random.default_rng([seed, case, STREAM])
        document, parameters = _vary(copy.deepcopy(base), rng)
        name = f"sweep-brake-{case}"
        document["scenario"].update(name=name, seed=int(rng.integers(1 << 31)))
        out.append(Variation("four-axle", case, BASE, parameters, document))
    return out


def _vary(document: Document, rng: np.random.Generator) -> tuple[Document, dict[str, Any]]:
    low = float(rng.uniform(0.03, 0.10))
    speed_kmh = float(rng.uniform(40.0, 80.0))
    # the brake is applied after COASTING_S at speed: the stretch begins up to 60 m later
    start = speed_kmh / KMH_PER_MPS * COASTING_S + float(rng.uniform(0.0, 60.0))
    length = float(rng.uniform(50.0, 600.0))
    clean = float(rng.uniform(0.25, 0.35))
    mass = float(rng.uniform(0.8, 1.2))
    accelerometer = bool(rng.random() < 0.5)
    bias = float(rng.uniform(-0.05, 0.05))
    radar = bool(rng.random() < 0.5)
    grade = (float(rng.uniform(-20.0, 20.0)), float(rng.uniform(-20.0, 20.0)))
    grade_change_m = float(rng.uniform(50.0, 400.0))
    document["track"] = {
        "distance_m": [0.0, start, start + 2.0, start + length, start + length + 2.0],
        "mu0": [clean, clean, low, low, clean],
        "clean_mu0": clean,
        "grade": {"distance_m": [0.0, grade_change_m], "per_mille": list(grade)},
    }
    document["initial"]["speed_mps"] = speed_kmh / KMH_PER_MPS
    document.setdefault("plant", {})["mass_kg"] = NOMINAL_MASS_KG * mass
    document.setdefault("observer", {}).setdefault("model", {})["mass_kg"] = NOMINAL_MASS_KG
    sensors = document.setdefault("sensors", {})
    sensors["accelerometer"] = {"present": accelerometer, "bias_mps2": bias}
    sensors["radar"] = {"present": radar}
    parameters: dict[str, Any] = {
        "stretch_mu": low,
        "stretch_start_m": start,
        "stretch_m": length,
        "clean_mu": clean,
        "speed_kmh": speed_kmh,
        "mass_factor": mass,
        "accelerometer": "yes" if accelerometer else "no",
        "accelerometer_bias_mps2": bias,
        "radar": "yes" if radar else "no",
        "grade_start_per_mille": grade[0],
        "grade_end_per_mille": grade[1],
        "grade_change_m": grade_change_m,
    }
    return document, parameters


def run_brake_case(variation: Variation) -> BrakeCase:
    scenario = parse_scenario(variation.document, source=variation.document["scenario"]["name"])
    results, _ = brake_test(scenario)
    return BrakeCase(
        variation, {source: dataclasses.asdict(result) for source, result in results.items()}
    )


def run_brake_sweep(cases: list[Variation], jobs: int) -> list[BrakeCase]:
    """Every variation, on ``jobs`` processes (1: in this one), in the given order."""
    if jobs <= 1:
        return [run_brake_case(v) for v in cases]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(run_brake_case, cases))
