"""Multi-case min-max tuning of an observer (paper 1, eq. 12).

The tuner variables are the fields a tuning dataclass lists in its ``TUNED``
class attribute (for ``ekf-pe`` the 14 of paper 1: the diagonals of ``Q`` and
``Z`` and the four gains of ``P``), searched by Nelder-Mead in the logarithms
of their magnitudes: each keeps its sign, as a gain's sign is physics.
The objective is the worst case over the given runs of

.. math::

    z_k = \\frac{1}{T_k}\\int \\sum_i c_{x,i} |x_i - \\hat x_i|
          + \\sum_j c_\\mu |\\mu_j - \\hat\\mu_j| \\, dt

with ``c_x,i = 1 / RMS(x_i)`` (each speed state relative to its own size) and
``c_mu = 10`` (0.1 of friction error weighs as much as a 100 % speed error),
and creep forces, where the observer estimates them, weighted by ``1/RMS(Fx)``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize

from railobs.arrays import FloatArray
from railobs.evaluation import EstimateSeries, run_observer
from railobs.observers import Observer
from railobs.runfile import Run

FRICTION_WEIGHT = 10.0
RANGE_DECADES = 2.0
"""Each variable stays within this many decades of its default (the paper's value). Unbounded, a run
on paper 1 drove the roller's measurement noise to 1e25, ignoring its (precise) encoder: right
only because the simulated model is exact, and no tuning to put beside a real rig."""

ObserverFactory = Callable[[Any, Run], Observer]
"""Builds the observer with a candidate tuning for one run."""


@dataclass(frozen=True)
class TuningResult:
    tuning: Any
    initial_objective: float
    objective: float
    evaluations: int
    per_case: tuple[float, ...]


def objective(run: Run, estimates: EstimateSeries) -> float:
    """``z_k`` of one run (see the module docstring), per second of run."""
    t = estimates.time_s
    total = np.zeros_like(t)
    for name in run.state_names:
        if name in estimates.names and name.endswith(("_radps", "_mps")):
            actual = np.interp(t, run.time_s, run.state_of(name))
            total += np.abs(estimates.column(name) - actual) / max(_rms(actual), 1e-12)
    for c, contact in enumerate(run.contact_names):
        mu_name, force_name = f"mu_{contact}", f"creep_force_{contact}_n"
        if mu_name in estimates.names:
            actual = np.interp(t, run.time_s, run.mu0[:, c])
            total += FRICTION_WEIGHT * np.abs(estimates.column(mu_name) - actual)
        if force_name in estimates.names:
            actual = np.interp(t, run.time_s, run.creep_force_n[:, c])
            total += np.abs(estimates.column(force_name) - actual) / max(_rms(actual), 1e-12)
    if not np.isfinite(total).all():
        return math.inf
    return float(np.trapezoid(total, t) / (t[-1] - t[0]))


def tune(
    initial: Any,
    runs: Sequence[Run],
    factory: ObserverFactory,
    *,
    max_evaluations: int,
    progress: Callable[[int, float], None] | None = None,
) -> TuningResult:
    """Minimise the worst case's objective over the tuning's positive numbers."""
    names, start = _flatten(initial)
    signs = np.sign(start)
    start_logs = np.log(np.abs(start))
    _, defaults = _flatten(type(initial)())
    span = RANGE_DECADES * np.log(10.0)
    low, high = np.log(np.abs(defaults)) - span, np.log(np.abs(defaults)) + span

    def per_case(tuning: Any) -> list[float]:
        scores = []
        for run in runs:
            observer = factory(tuning, run)
            estimates = run_observer(observer, run.measurements, 0.0, float(run.time_s[-1]))
            scores.append(objective(run, estimates))
        return scores

    evaluations = 0

    def worst(logs: FloatArray) -> float:
        nonlocal evaluations
        evaluations += 1
        logs = np.clip(logs, low, high)
        value = max(per_case(_unflatten(initial, names, signs * np.exp(logs))))
        if progress is not None:
            progress(evaluations, value)
        return value

    initial_objective = worst(start_logs)
    result = minimize(
        worst,
        start_logs,
        method="Nelder-Mead",
        options={"maxfev": max(max_evaluations - 1, 1), "xatol": 1e-3, "fatol": 1e-6},
    )
    improved = result.fun < initial_objective
    best_logs = np.clip(result.x, low, high)
    best = _unflatten(initial, names, signs * np.exp(best_logs)) if improved else initial
    scores = per_case(best)
    return TuningResult(best, initial_objective, max(scores), evaluations, tuple(scores))


def _flatten(tuning: Any) -> tuple[list[tuple[str, int | None]], FloatArray]:
    """The ``TUNED`` fields of a tuning dataclass (numbers or tuples of them), as a vector."""
    names: list[tuple[str, int | None]] = []
    values: list[float] = []
    for name in type(tuning).TUNED:
        value = getattr(tuning, name)
        elements = [(None, value)] if isinstance(value, float) else list(enumerate(value))
        for index, element in elements:
            if not element:
                raise ValueError(f"tuner variable {name} is zero: its sign cannot be tuned")
            names.append((name, index))
            values.append(float(element))
    return names, np.array(values)


def _unflatten(tuning: Any, names: list[tuple[str, int | None]], values: FloatArray) -> Any:
    changes: dict[str, Any] = {}
    for (name, index), value in zip(names, values.tolist(), strict=True):
        if index is None:
            changes[name] = value
        else:
            current = list(changes.get(name, getattr(tuning, name)))
            current[index] = value
            changes[name] = tuple(current)
    return dataclasses.replace(tuning, **changes)


def render_tuned_file(observer: str, result: TuningResult, cases: Sequence[str]) -> str:
    """A tuned file: ``observer`` and ``[tuning]``, readable by ``railobs eval --tuning``."""
    lines = [
        f"# Written by `railobs tune` for {observer} on {', '.join(cases)}.",
        f"# Worst-case objective {result.initial_objective:.5g} -> {result.objective:.5g} "
        f"in {result.evaluations} evaluations; per case "
        + ", ".join(f"{score:.5g}" for score in result.per_case),
        f'observer = "{observer}"',
        "",
        "[tuning]",
    ]
    for field in dataclasses.fields(result.tuning):
        value = getattr(result.tuning, field.name)
        if hasattr(value, "value"):
            value = value.value
        lines.append(f"{field.name} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


def _rms(values: FloatArray) -> float:
    return float(np.sqrt(np.mean(values * values)))
