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

from railobs.contact.polach import FloatArray
from railobs.plants import Plant

SLACK_SHARE = 0.05
SLACK_FLOOR = 0.5
"""``s``'s parts: a share of the speed, and rad/s."""


class RateCheck:
    """The rate-of-change check over a gateway's channel store."""

    def __init__(self, plant: Plant, channels: Sequence[str]) -> None:
        """``channels``: the store's channel names, in its order."""
        self._plant = plant
        self._checked = [i for i, name in enumerate(channels) if name in plant.state_names]
        self._state_of = [plant.state_names.index(channels[i]) for i in self._checked]
        self._inputs = [channels.index(n) if n in channels else -1 for n in plant.input_names]
        self._x = plant.initial_state(0.0)
        self._taken = np.full(len(channels), np.nan)
        self._taken_at_s = np.full(len(channels), -math.inf)
        self._refused_at_s = np.full(len(channels), np.nan)
        self.refused = 0
        """Samples refused since start."""

    def __call__(self, values: FloatArray, ages_s: FloatArray, t_s: float) -> list[int]:
        """The channels (store indices) whose value this tick moved too fast; ``ages_s`` and
        ``t_s`` in plant seconds. Each is counted once per sample."""
        x = self._x.copy()
        x[self._state_of] = np.where(np.isfinite(values[self._checked]), values[self._checked], 0)
        u = np.array([values[i] if i >= 0 else np.nan for i in self._inputs])
        bounds = self._plant.max_rates(x, u) if np.isfinite(u).all() else None
        implausible = []
        for i, state in zip(self._checked, self._state_of, strict=True):
            value, age = float(values[i]), float(ages_s[i])
            if not (math.isfinite(value) and math.isfinite(age)):
                continue
            sampled_s = t_s - age
            taken = float(self._taken[i])
            if math.isfinite(taken) and bounds is not None:
                allowed = float(bounds[state]) * (sampled_s - self._taken_at_s[i])
                if abs(value - taken) > allowed + SLACK_SHARE * abs(taken) + SLACK_FLOOR:
                    if self._refused_at_s[i] != sampled_s:
                        self._refused_at_s[i] = sampled_s
                        self.refused += 1
                    implausible.append(i)
                    continue
            self._taken[i], self._taken_at_s[i] = value, sampled_s
        return implausible
