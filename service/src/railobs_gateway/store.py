"""The latest-value store: the newest accepted value of every channel and when it arrived.

The receive thread writes, the loop reads; a lock keeps a channel's value
and its time together. Ages come from the loop's own monotonic clock.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence

import numpy as np

from railobs.arrays import FloatArray
from railobs.canbus.codec import Reading


class LatestValues:
    def __init__(self, channels: Sequence[str]) -> None:
        self.channels = tuple(channels)
        self._index = {name: i for i, name in enumerate(self.channels)}
        self._values = [math.nan] * len(self.channels)
        self._times = [-math.inf] * len(self.channels)
        self._lock = threading.Lock()

    def index_of(self, names: Sequence[str]) -> np.ndarray:
        """Positions of ``names`` in the snapshot arrays (-1: a channel the bus never carries)."""
        return np.array([self._index.get(name, -1) for name in names], dtype=np.intp)

    def put(self, reading: Reading, arrived_s: float) -> None:
        with self._lock:
            for channel, value in zip(reading.channels, reading.values, strict=True):
                i = self._index[channel]
                self._values[i] = value
                self._times[i] = arrived_s

    def snapshot(self, now_s: float) -> tuple[FloatArray, FloatArray]:
        """``(values, ages)`` of every channel, NaN and infinity for one never received."""
        with self._lock:
            values = np.array([*self._values, math.nan])
            times = np.array([*self._times, -math.inf])
        return values, now_s - times

    def clear(self) -> None:
        with self._lock:
            self._values = [math.nan] * len(self.channels)
            self._times = [-math.inf] * len(self.channels)
