"""Measured speeds that moved faster than the plant can: not taken, counted and flagged.

A wheel or roller speed cannot change faster than its torque and the most friction any
contact transmits allow (``Plant.max_rates``, friction up to its normal force). Between
the value last taken, sampled at ``t_0``, and a new one sampled at ``t``:

.. math::

    |y - y_0| \\le \\dot y_{max} (t - t_0) + s, \\qquad s = 0.05 |y_0| + 0.5

(``s``, **assumed**: well above the encoders' noise and quantisation). A value beyond it
is left out of this tick (its age is set to ``inf``: the observers predict that channel
and flag it), counted once per sample, and its frame flagged. The bound grows with the
time since the value last taken, so a channel that truly moved is taken again as soon as
the plant could have got there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from railobs.arrays import FloatArray
from railobs.plants import Plant

SLACK_SHARE = 0.05
SLACK_FLOOR = 0.5
"""``s``'s parts: a share of the speed, and rad/s."""


class SpeedPlausibility:
    """A speed that changed faster than the plant can move it, over a gateway's channel store."""

    def __init__(self, plant: Plant, channels: Sequence[str]) -> None:
        """``channels``: the store's channel names, in its order."""
        self._plant = plant
        checked = [i for i, name in enumerate(channels) if name in plant.state_names]
        self._checked = np.array(checked, dtype=np.intp)
        self._state_of = np.array([plant.state_names.index(channels[i]) for i in checked],
                                  dtype=np.intp)  # fmt: skip
        inputs = [channels.index(n) if n in channels else -1 for n in plant.input_names]
        self._input_at = np.array([max(i, 0) for i in inputs], dtype=np.intp)
        self._input_missing = np.array([i < 0 for i in inputs], dtype=bool)
        self._x = plant.initial_state(0.0)
        self._taken = np.full(len(channels), np.nan)
        self._taken_at_s = np.full(len(channels), -math.inf)
        self._refused_at_s = np.full(len(channels), np.nan)
        self.refused = 0
        """Samples refused since start."""

    def __call__(self, values: FloatArray, ages_s: FloatArray, t_s: float) -> list[int]:
        """The channels (store indices) whose value this tick moved too fast; ``ages_s`` and
        ``t_s`` in plant seconds. Each is counted once per sample."""
        checked = self._checked
        value, sampled_s = values[checked], t_s - ages_s[checked]
        usable = np.isfinite(value) & np.isfinite(sampled_s)
        x = self._x.copy()
        x[self._state_of] = np.where(np.isfinite(value), value, 0.0)
        u = np.where(self._input_missing, np.nan, values[self._input_at])
        taken = self._taken[checked]
        too_fast = np.zeros(len(checked), dtype=bool)
        if np.isfinite(u).all():  # without every torque, no speed is judged
            bounds = self._plant.max_rates(x, u)[self._state_of]
            with np.errstate(invalid="ignore"):  # never taken yet: NaN, judged not too fast
                allowed = bounds * (sampled_s - self._taken_at_s[checked])
                slack = allowed + SLACK_SHARE * np.abs(taken) + SLACK_FLOOR
                too_fast = usable & np.isfinite(taken) & (np.abs(value - taken) > slack)
        new = too_fast & (self._refused_at_s[checked] != sampled_s)
        self.refused += int(new.sum())
        self._refused_at_s[checked[new]] = sampled_s[new]
        good = usable & ~too_fast
        self._taken[checked[good]] = value[good]
        self._taken_at_s[checked[good]] = sampled_s[good]
        return [int(i) for i in checked[too_fast]]
