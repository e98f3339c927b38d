"""Running an observer offline over recorded channels, at its fixed rate.

At each tick the observer gets, for each channel it names, the latest sample
at or before the tick and that sample's age: the same latest-value view the
gateway gives it live. A channel the recording lacks is missing throughout.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from railobs.arrays import FloatArray
from railobs.observers.base import Estimate, Observer
from railobs.runfile import Measurement


@dataclass(frozen=True)
class EstimateSeries:
    """An observer's estimates at every tick."""

    names: tuple[str, ...]
    time_s: FloatArray
    values: FloatArray
    std: FloatArray
    valid: np.ndarray
    health: np.ndarray
    nis: FloatArray

    @classmethod
    def of(
        cls, names: tuple[str, ...], time_s: FloatArray, estimates: Sequence[Estimate]
    ) -> EstimateSeries:
        """The series of ``estimates`` (one a tick, stamped ``time_s``)."""
        return cls(
            names,
            np.asarray(time_s, dtype=float),
            np.array([e.values for e in estimates]),
            np.array([e.std for e in estimates]),
            np.array([e.valid for e in estimates]),
            np.array([e.health for e in estimates]),
            np.array([e.nis for e in estimates]),
        )

    def column(self, name: str) -> FloatArray:
        return np.asarray(self.values[:, self.names.index(name)], dtype=float)

    def std_of(self, name: str) -> FloatArray:
        return np.asarray(self.std[:, self.names.index(name)], dtype=float)


def latest_values(
    channels: Mapping[str, Measurement], names: tuple[str, ...], ticks_s: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``(values, ages)``, each ``(ticks, channels)``: sample-and-hold with the sample's age."""
    values = np.full((ticks_s.size, len(names)), np.nan)
    ages = np.full((ticks_s.size, len(names)), np.inf)
    for column, name in enumerate(names):
        channel = channels.get(name)
        if channel is None or channel.time_s.size == 0:
            continue
        index = np.searchsorted(channel.time_s, ticks_s + 1e-9, side="right") - 1
        seen = index >= 0
        values[seen, column] = channel.value[index[seen]]
        ages[seen, column] = ticks_s[seen] - channel.time_s[index[seen]]
    return values, ages


def run_observer(
    observer: Observer,
    channels: Mapping[str, Measurement],
    start_s: float,
    end_s: float,
) -> EstimateSeries:
    """Step ``observer`` at its rate from ``start_s`` to ``end_s`` over ``channels``."""
    period = observer.settings.period_s
    count = int(np.floor((end_s - start_s) / period + 1e-9))
    ticks = np.asarray(start_s + period * np.arange(1, count + 1), dtype=float)
    inputs, input_ages = latest_values(channels, observer.input_names, ticks)
    measured, measured_ages = latest_values(channels, observer.measurement_names, ticks)
    values = np.empty((ticks.size, len(observer.estimate_names)))
    std = np.empty_like(values)
    valid = np.empty((ticks.size, len(observer.estimate_names)), dtype=bool)
    health = np.empty(ticks.size, dtype=np.int64)
    nis = np.empty(ticks.size)
    for k, t in enumerate(ticks):
        estimate = observer.step(float(t), inputs[k], input_ages[k], measured[k], measured_ages[k])
        values[k] = estimate.values
        std[k] = estimate.std
        valid[k] = estimate.valid
        health[k] = estimate.health
        nis[k] = estimate.nis
    return EstimateSeries(observer.estimate_names, ticks, values, std, valid, health, nis)
