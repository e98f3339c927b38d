"""Piecewise-linear profiles over time: track friction, command demands."""

from __future__ import annotations

import bisect
import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from railobs.config import ConfigError


@dataclass(frozen=True)
class PiecewiseLinear:
    """``value(t)``, linear between breakpoints and constant outside them.

    Two breakpoints at the same time make a step: the later one holds from
    that instant on.
    """

    time_s: NDArray[np.float64]
    values: NDArray[np.float64]

    @classmethod
    def from_lists(
        cls, time_s: tuple[float, ...], values: tuple[float, ...], *, source: str, key: str
    ) -> PiecewiseLinear:
        """Validated breakpoints: at least one, as many values as times, times non-decreasing."""
        if not time_s:
            raise ConfigError(source, key, "needs at least one breakpoint")
        if len(values) != len(time_s):
            raise ConfigError(
                source, key, f"has {len(values)} values for {len(time_s)} times in time_s"
            )
        times = np.asarray(time_s, dtype=float)
        if np.any(np.diff(times) < 0):
            raise ConfigError(source, f"{key} time_s", "times must not decrease")
        return cls(times, np.asarray(values, dtype=float))

    def __call__(self, t_s: float) -> float:
        """The value at ``t_s`` (scalar path: the simulator calls it every step)."""
        times, values = self._lists
        index = bisect.bisect_right(times, t_s)
        if index == 0:
            return values[0]
        if index == len(times):
            return values[-1]
        t0, t1 = times[index - 1], times[index]
        v0, v1 = values[index - 1], values[index]
        return v0 + (v1 - v0) * (t_s - t0) / (t1 - t0)

    def sample(self, times_s: NDArray[np.float64]) -> NDArray[np.float64]:
        """The value at each of ``times_s``."""
        last = len(self.time_s) - 1
        index = np.clip(np.searchsorted(self.time_s, times_s, side="right"), 1, max(last, 1))
        if last == 0:
            return np.full(times_s.shape, self.values[0])
        t0, t1 = self.time_s[index - 1], self.time_s[index]
        v0, v1 = self.values[index - 1], self.values[index]
        share = np.clip((times_s - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0)
        return np.asarray(np.where(t1 > t0, v0 + (v1 - v0) * share, v1), dtype=float)

    @functools.cached_property
    def _lists(self) -> tuple[list[float], list[float]]:
        """Breakpoints as Python lists: bisect on them is several times faster than NumPy."""
        return self.time_s.tolist(), self.values.tolist()
