"""The low-adhesion brake test (docs/model.md sec. 9.4): one stop, once per reference.

After UIC 541-05 / EN 15595's track tests: a stop at full braking demand with the friction
low over a stretch. The scenario is run with its slide control on each reference in turn
(``truth``, ``estimates``, ``fastest-axle``: :mod:`railobs_sim.speed_reference`) and each run
is scored:

- ``stopping_distance_m``: from the first braking command to the stop;
- ``adhesion_utilisation``: over the low stretch (every axle on a friction below the track's
  highest), the mean deceleration divided by ``g`` times the mean friction the axles had
  there (``mean_k mu_k``, after conditioning); UIC 541-05 asks above 0.85;
- ``stopping_distance_extension_pct``: against the ``truth`` reference's stop;
- ``longest_lock_s``: the longest time any axle turned slower than 20 % of the vehicle's
  speed while it moved (a wheel flat in the making);
- ``vehicle_speed_valid_share``, ``vehicle_speed_max_err_kmh``: the share of the stop (from
  the first braking command) the reference's vehicle speed was valid, and its largest error
  then; ``vehicle_speed_max_err_pct`` the same relative to the speed, above 10 km/h;
  ``vehicle_speed_coverage`` and ``vehicle_speed_beyond_3sigma``: for a reference with a
  sigma (the estimates), the share of its valid samples within ``+-2 sigma`` of the truth
  and beyond ``3 sigma``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass

import numpy as np

from railobs.arrays import FloatArray
from railobs.evaluation import EstimateSeries
from railobs.plants import Plant
from railobs.plants.locomotive import GRAVITY_MPS2
from railobs.runfile import Run
from railobs.units import KMH_PER_MPS
from railobs_sim.controllers import Reference, Source
from railobs_sim.runner import simulate_in_loop
from railobs_sim.scenario import Scenario
from railobs_sim.speed_reference import AxleReference, EstimatedReference

REFERENCES = ("truth", "estimates", "fastest-axle")
LOCK_SHARE = 0.2
"""An axle turning slower than this share of the vehicle's speed is locked."""
MOVING_MPS = 0.5
"""The vehicle moves above this (the speed limiter fades the brakes out below it)."""


@dataclass(frozen=True)
class BrakeResult:
    stopping_distance_m: float
    adhesion_utilisation: float | None
    stopping_distance_extension_pct: float
    longest_lock_s: float
    vehicle_speed_valid_share: float
    vehicle_speed_max_err_kmh: float | None
    vehicle_speed_max_err_pct: float | None
    vehicle_speed_coverage: float | None
    """The share of the stop whose true speed was within the reference's ``+-2 sigma``
    (None: a reference that publishes no sigma)."""
    vehicle_speed_beyond_3sigma: float | None
    """The share of its valid samples more than three of its sigmas off."""


@dataclass(frozen=True)
class BrakeRun:
    """One reference's run, for the figure."""

    run: Run
    reference_time_s: FloatArray
    reference_speed_mps: FloatArray
    """The vehicle speed the control acted on (NaN where it was not valid)."""
    reference_std_mps: FloatArray
    """Its published standard deviation (NaN for a reference that publishes none)."""
    estimates: EstimateSeries | None = None
    """Every estimate the observer published, for the reference that is one."""


def with_reference(scenario: Scenario, source: str) -> Scenario:
    """``scenario`` with its slide control on ``source``."""
    settings = scenario.settings
    command = settings.command
    reference = dataclasses.replace(command.reference, source=Source(source))
    command = dataclasses.replace(command, reference=reference)
    return dataclasses.replace(scenario, settings=dataclasses.replace(settings, command=command))


def brake_test(scenario: Scenario) -> tuple[dict[str, BrakeResult], dict[str, BrakeRun]]:
    """Run ``scenario`` once per reference; the scores and the runs, keyed by reference."""
    runs = {source: _run(with_reference(scenario, source)) for source in REFERENCES}
    truth_distance = _stopping_distance_m(runs["truth"].run)
    results = {}
    for source, braked in runs.items():
        distance = _stopping_distance_m(braked.run)
        valid_share, error_kmh, error_pct = _reference_error(braked)
        results[source] = BrakeResult(
            stopping_distance_m=distance,
            adhesion_utilisation=_adhesion_utilisation(braked.run, scenario.plant),
            stopping_distance_extension_pct=100.0 * (distance / truth_distance - 1.0),
            longest_lock_s=_longest_lock_s(braked.run),
            vehicle_speed_valid_share=valid_share,
            vehicle_speed_max_err_kmh=error_kmh,
            vehicle_speed_max_err_pct=error_pct,
            **_calibration(braked),
        )
    return results, runs


def as_json(results: dict[str, BrakeResult]) -> dict[str, dict[str, float | None]]:
    return {source: asdict(result) for source, result in results.items()}


def _run(scenario: Scenario) -> BrakeRun:
    run, reference = simulate_in_loop(scenario)
    estimates = None
    if isinstance(reference, EstimatedReference) and reference.log:
        log = reference.log
        times = np.array([e.time_s for e in log])
        estimates = EstimateSeries.of(reference.observer.estimate_names, times, log)
    return BrakeRun(run, *_reference_series(reference, run), estimates=estimates)


def _reference_series(reference: Reference, run: Run) -> tuple[FloatArray, FloatArray, FloatArray]:
    if isinstance(reference, EstimatedReference):
        index = reference.observer.estimate_names.index("reference_speed_mps")
        times = np.array([e.time_s for e in reference.log])
        speeds = np.array([e.values[index] if e.valid[index] else np.nan for e in reference.log])
        return times, speeds, np.array([e.std[index] for e in reference.log])
    if isinstance(reference, AxleReference):
        logged = np.array(reference.log).reshape(-1, 2)
        return logged[:, 0], logged[:, 1], np.full(len(logged), np.nan)
    return run.time_s, run.reference_speed_mps, np.full(run.time_s.size, np.nan)


def _braking_start(run: Run) -> int:
    braking = np.flatnonzero((run.input < 0.0).any(axis=1))
    return int(braking[0]) if braking.size else 0


def _stopping_distance_m(run: Run) -> float:
    distance = run.state_of("distance_m")
    return float(distance[-1] - distance[_braking_start(run)])


def _adhesion_utilisation(run: Run, plant: Plant) -> float | None:
    """The mean deceleration the brakes achieved over the low stretch (the grade's pull
    ``g sin(theta)`` taken out of the vehicle's) over ``g`` times the mean friction there."""
    start = _braking_start(run)
    speed = run.reference_speed_mps
    low = (run.mu0 < run.mu0.max() - 1e-9).all(axis=1) & (speed > MOVING_MPS)
    low[:start] = False
    if low.sum() < 2:
        return None
    dt = np.diff(run.time_s, prepend=run.time_s[0])
    deceleration = -np.gradient(speed, run.time_s) - plant.grade_pull_mps2(run.state)
    mean_deceleration = float(np.sum(deceleration[low] * dt[low]) / np.sum(dt[low]))
    return mean_deceleration / (GRAVITY_MPS2 * float(run.mu0[low].mean()))


def _longest_lock_s(run: Run) -> float:
    speed = run.reference_speed_mps
    locked = (run.wheel_speed_mps < LOCK_SHARE * speed[:, None]).any(axis=1) & (speed > MOVING_MPS)
    longest = current = 0.0
    dt = float(np.median(np.diff(run.time_s)))
    for is_locked in locked:
        current = current + dt if is_locked else 0.0
        longest = max(longest, current)
    return longest


def _reference_error(braked: BrakeRun) -> tuple[float, float | None, float | None]:
    """The share of the reference's samples over the stop (from the first braking command,
    while the vehicle moves) that were valid, and its largest error then (above 10 km/h)."""
    run = braked.run
    truth = np.interp(braked.reference_time_s, run.time_s, run.reference_speed_mps)
    braking_s = float(run.time_s[_braking_start(run)])
    moving = (truth > MOVING_MPS) & (braked.reference_time_s >= braking_s)
    valid = np.isfinite(braked.reference_speed_mps) & moving
    share = float(valid.sum() / max(int(moving.sum()), 1))
    counted = valid & (truth * KMH_PER_MPS > 10.0)
    if not counted.any():
        return share, None, None
    error = np.abs(braked.reference_speed_mps[counted] - truth[counted])
    return share, float(error.max() * KMH_PER_MPS), float(100.0 * (error / truth[counted]).max())


def _calibration(braked: BrakeRun) -> dict[str, float | None]:
    """``vehicle_speed_coverage`` and ``vehicle_speed_beyond_3sigma`` over the stop."""
    run, sigma = braked.run, braked.reference_std_mps
    truth = np.interp(braked.reference_time_s, run.time_s, run.reference_speed_mps)
    stop = (truth > MOVING_MPS) & (
        braked.reference_time_s >= float(run.time_s[_braking_start(run)])
    )
    if not np.isfinite(sigma[stop]).any():
        return {"vehicle_speed_coverage": None, "vehicle_speed_beyond_3sigma": None}
    valid = stop & np.isfinite(braked.reference_speed_mps)
    if not valid.any():
        return {"vehicle_speed_coverage": None, "vehicle_speed_beyond_3sigma": None}
    error = np.abs(braked.reference_speed_mps - truth)[valid]
    return {
        "vehicle_speed_coverage": float(np.mean(error <= 2.0 * sigma[valid])),
        "vehicle_speed_beyond_3sigma": float(np.mean(error > 3.0 * sigma[valid])),
    }
