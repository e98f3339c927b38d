"""How far an observer's estimates are from a run's truth (the fields of ``railobs eval --json``).

Every metric compares the estimates at the observer's ticks with the truth
interpolated there; a metric the observer or the run cannot support is None.
A recorded CAN log has no truth: its reference (encoders, force-torque
sensors) leaves unknown series NaN, and the metrics that need them are None.

- ``speed_rms_rel_err_pct``: the worst, over the estimated speed states, of
  RMS(error) / RMS(truth), in %.
- ``mu_mae``, ``mu_max_err``: friction coefficient error (estimate against the
  track's ``mu0`` under each contact) while that contact transmits force,
  ``|Fx|`` above 20 % of its maximum; mean and maximum over contacts.
- ``creep_force_err_norm``: paper 2's ``int |dFx| dt / (t_end mean|Fx|)``,
  averaged over contacts.
- ``brake_distance_err_m``: ``|int v_hat dt - int v dt|`` from the last maximum
  of the reference speed to the end, when the run brakes to a stop;
  ``brake_distance_err_pct`` the same as a share of the true distance, ``int v dt``.
- ``vehicle_speed_max_err_kmh``, ``vehicle_speed_max_err_pct``: the largest
  reference (vehicle or roller) speed error while the truth is above 10 km/h.
- ``mu_mae_whole_run``: the friction coefficient's mean error over every tick,
  coasting included (``mu_mae`` sees only the loaded ones).
- ``mu_mae_observable``: its mean error over the ticks each contact's estimate
  says the friction is observable now (flagged valid); None if it never does.
- ``coverage``: per estimate with a truth, the share of ticks whose truth lies
  within ``+-2 sigma`` of the estimate (``sigma`` its published standard deviation);
  a correction's truth is the run's (:attr:`railobs.runfile.Run.true_corrections`).
- ``not_valid_share``: per estimate, the share of ticks it was flagged not valid.
- ``valid_max_err``: per estimate with a truth, its largest error while flagged
  valid, in its unit (None: never valid); ``valid_max_err_pct`` the same for
  the speeds in m/s, relative to the truth while it is above 10 km/h;
  ``valid_beyond_3sigma`` the share of the valid ticks whose error is more than
  three of their published standard deviations.
- ``adhesion_bound_held``: per contact's utilised adhesion ``|Fx| / Fz``, the
  share of its valid ticks on which it lay below the contact's true friction
  plus two of its deviations: how often "the friction is at least this" held
  (None: never valid).
- ``finite``: no NaN or infinity in any estimate.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from railobs.arrays import FloatArray
from railobs.evaluation import EstimateSeries
from railobs.runfile import Run
from railobs.units import KMH_PER_MPS

FORCE_SHARE = 0.2
VEHICLE_SPEED_FLOOR_KMH = 10.0
STOPPED_MPS = 0.1

AtTicks = Callable[[FloatArray], FloatArray]
"""A truth series, interpolated at the observer's ticks."""


@dataclass(frozen=True)
class Metrics:
    observer: str
    scenario: str
    speed_rms_rel_err_pct: float | None
    mu_mae: float | None
    mu_max_err: float | None
    creep_force_err_norm: float | None
    brake_distance_err_m: float | None
    brake_distance_err_pct: float | None
    vehicle_speed_max_err_kmh: float | None
    vehicle_speed_max_err_pct: float | None
    mu_mae_whole_run: float | None
    mu_mae_observable: float | None
    coverage: dict[str, float]
    not_valid_share: dict[str, float]
    valid_max_err: dict[str, float | None]
    valid_max_err_pct: dict[str, float | None]
    valid_beyond_3sigma: dict[str, float | None]
    adhesion_bound_held: dict[str, float | None]
    finite: bool

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def evaluate(run: Run, estimates: EstimateSeries, observer: str) -> Metrics:
    """All metrics of ``estimates`` against ``run``'s truth."""
    t = estimates.time_s

    def truth(series: FloatArray) -> FloatArray:
        return np.interp(t, run.time_s, series)

    finite = bool(np.isfinite(estimates.values).all())
    speed = _speed_error(run, estimates, truth)
    mu_mae, mu_max = _friction_error(run, estimates, truth)
    force = _force_error(run, estimates, truth)
    distance, distance_pct = _brake_distance_error(run, estimates, truth)
    vehicle_kmh, vehicle_pct = _vehicle_speed_error(run, estimates, truth)
    truths = {
        name: truth(series)
        for name in estimates.names
        if (series := truth_of(run, name)) is not None and _known(series)
    }
    errors = {name: estimates.column(name) - actual for name, actual in truths.items()}
    valid = {name: estimates.valid[:, estimates.names.index(name)] for name in errors}
    mu_errors = [np.abs(e) for name, e in errors.items() if name.startswith("mu_")]
    mu_observable = [np.abs(e)[valid[n]] for n, e in errors.items() if n.startswith("mu_")]
    observed = np.concatenate(mu_observable) if mu_observable else np.empty(0)
    return Metrics(
        observer=observer,
        scenario=str(run.meta.get("scenario", "")),
        speed_rms_rel_err_pct=speed,
        mu_mae=mu_mae,
        mu_max_err=mu_max,
        creep_force_err_norm=force,
        brake_distance_err_m=distance,
        brake_distance_err_pct=distance_pct,
        vehicle_speed_max_err_kmh=vehicle_kmh,
        vehicle_speed_max_err_pct=vehicle_pct,
        mu_mae_whole_run=float(np.mean(mu_errors)) if mu_errors else None,
        mu_mae_observable=float(observed.mean()) if observed.size else None,
        coverage={
            name: float(np.mean(np.abs(e) <= 2.0 * estimates.std_of(name)))
            for name, e in errors.items()
        },
        not_valid_share={
            name: float(np.mean(~estimates.valid[:, i])) for i, name in enumerate(estimates.names)
        },
        valid_max_err={
            name: float(np.abs(e[valid[name]]).max()) if valid[name].any() else None
            for name, e in errors.items()
        },
        valid_max_err_pct={
            name: _valid_relative_error(e, truths[name], valid[name])
            for name, e in errors.items()
            if name.endswith("_mps") and not name.startswith("slip_velocity")
        },
        valid_beyond_3sigma={
            name: (
                float(np.mean(np.abs(e[valid[name]]) > 3.0 * estimates.std_of(name)[valid[name]]))
                if valid[name].any()
                else None
            )
            for name, e in errors.items()
        },
        adhesion_bound_held=_adhesion_bound_held(run, estimates, truth),
        finite=finite,
    )


def truth_of(run: Run, name: str) -> FloatArray | None:
    """The run's true value of estimate ``name`` at its samples (None: the run has none)."""
    if name in run.state_names:
        return run.state_of(name)
    if name == "reference_speed_mps":
        return run.reference_speed_mps
    if name in run.true_corrections:
        return np.asarray(run.true_corrections[name], dtype=float)
    if name == "slip_velocity_mps":
        return np.asarray(run.wheel_speed_mps[:, 0] - run.reference_speed_mps, dtype=float)
    for c, contact in enumerate(run.contact_names):
        if name == f"mu_{contact}":
            return np.asarray(run.mu0[:, c], dtype=float)
        if name == f"creep_force_{contact}_n":
            return np.asarray(run.creep_force_n[:, c], dtype=float)
        if name == f"slip_velocity_{contact}_mps":
            return np.asarray(run.wheel_speed_mps[:, c] - run.reference_speed_mps, dtype=float)
        if name == f"adhesion_{contact}":
            return np.abs(run.creep_force_n[:, c] / run.normal_force_n[:, c])
    return None


def _adhesion_bound_held(
    run: Run, estimates: EstimateSeries, truth: AtTicks
) -> dict[str, float | None]:
    held: dict[str, float | None] = {}
    for c, contact in enumerate(run.contact_names):
        name = f"adhesion_{contact}"
        if name not in estimates.names or not _known(run.mu0[:, c]):
            continue
        valid = estimates.valid[:, estimates.names.index(name)]
        bound = truth(run.mu0[:, c]) + 2.0 * estimates.std_of(name)
        below = estimates.column(name)[valid] <= bound[valid]
        held[name] = float(below.mean()) if valid.any() else None
    return held


def _valid_relative_error(error: FloatArray, actual: FloatArray, valid: np.ndarray) -> float | None:
    floor = VEHICLE_SPEED_FLOOR_KMH / KMH_PER_MPS
    counted = valid & (np.abs(actual) > floor)
    if not counted.any():
        return None
    return float(100.0 * np.max(np.abs(error[counted]) / np.abs(actual[counted])))


def _speed_error(run: Run, estimates: EstimateSeries, truth: AtTicks) -> float | None:
    worst = None
    for name in run.state_names:
        if (
            name in estimates.names
            and name.endswith(("_radps", "_mps"))
            and _known(run.state_of(name))
        ):
            actual = truth(run.state_of(name))
            error = estimates.column(name) - actual
            relative = 100.0 * _rms(error) / max(_rms(actual), 1e-12)
            worst = relative if worst is None else max(worst, relative)
    return worst


def _friction_error(
    run: Run, estimates: EstimateSeries, truth: AtTicks
) -> tuple[float | None, float | None]:
    errors = []
    for c, contact in enumerate(run.contact_names):
        name = f"mu_{contact}"
        if name not in estimates.names or not _known(run.mu0[:, c], run.creep_force_n[:, c]):
            continue
        force = np.abs(truth(run.creep_force_n[:, c]))
        loaded = force > FORCE_SHARE * force.max()
        actual = truth(run.mu0[:, c])
        errors.append(np.abs(estimates.column(name) - actual)[loaded])
    joined = np.concatenate(errors) if errors else np.empty(0)
    if not joined.size:  # no contact transmitted force: nothing to score
        return None, None
    return float(joined.mean()), float(joined.max())


def _force_error(run: Run, estimates: EstimateSeries, truth: AtTicks) -> float | None:
    scores = []
    duration = float(estimates.time_s[-1] - estimates.time_s[0])
    for c, contact in enumerate(run.contact_names):
        name = f"creep_force_{contact}_n"
        if name not in estimates.names or not _known(run.creep_force_n[:, c]):
            continue
        actual = truth(run.creep_force_n[:, c])
        error = np.abs(estimates.column(name) - actual)
        scores.append(
            float(np.trapezoid(error, estimates.time_s))
            / (duration * max(float(np.mean(np.abs(actual))), 1e-12))
        )
    return float(np.mean(scores)) if scores else None


def _brake_distance_error(
    run: Run, estimates: EstimateSeries, truth: AtTicks
) -> tuple[float | None, float | None]:
    """The braking distance's error, in m and in % of the true distance."""
    speed = run.reference_speed_mps
    if not _known(speed) or "reference_speed_mps" not in estimates.names or speed[-1] > STOPPED_MPS:
        return None, None
    start_s = float(run.time_s[int(np.argmax(speed))])
    braking = estimates.time_s >= start_s
    if braking.sum() < 2:
        return None, None
    t = estimates.time_s[braking]
    actual = float(np.trapezoid(truth(speed)[braking], t))
    error = abs(float(np.trapezoid(estimates.column("reference_speed_mps")[braking], t)) - actual)
    return error, (100.0 * error / actual if actual > 0.0 else None)


def _vehicle_speed_error(
    run: Run, estimates: EstimateSeries, truth: AtTicks
) -> tuple[float | None, float | None]:
    if "reference_speed_mps" not in estimates.names or not _known(run.reference_speed_mps):
        return None, None
    actual = truth(run.reference_speed_mps)
    moving = actual * KMH_PER_MPS > VEHICLE_SPEED_FLOOR_KMH
    if not moving.any():
        return None, None
    error = np.abs(estimates.column("reference_speed_mps") - actual)[moving]
    return (
        float(error.max() * KMH_PER_MPS),
        float(100.0 * np.max(error / actual[moving])),
    )


def _known(*series: FloatArray) -> bool:
    return all(bool(np.isfinite(s).all()) for s in series)


def _rms(values: FloatArray) -> float:
    return float(np.sqrt(np.mean(values * values)))
