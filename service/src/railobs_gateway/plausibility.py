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
    """A speed that changed faster than the plant can move it, over a gateway's channel store.

    Judged on plain floats, a channel at a time: on the five to ten speeds a plant has, NumPy's
    per-call cost was most of the check (75 us a tick on paper 1's rig, 12 with floats)."""

    def __init__(self, plant: Plant, channels: Sequence[str]) -> None:
        """``channels``: the store's channel names, in its order."""
        self._plant = plant
        self._checked = [i for i, name in enumerate(channels) if name in plant.state_names]
        self._state_of = [plant.state_names.index(channels[i]) for i in self._checked]
        self._states_at = np.array(self._state_of, dtype=np.intp)
        self._input_at = [channels.index(n) if n in channels else -1 for n in plant.input_names]
        self._x = plant.initial_state(0.0)
        self._taken = [math.nan] * len(channels)
        self._taken_at_s = [-math.inf] * len(channels)
        self._refused_at_s = [math.nan] * len(channels)
        self.refused = 0
        """Samples refused since start."""

    def __call__(self, values: FloatArray, ages_s: FloatArray, t_s: float) -> list[int]:
        """The channels (store indices) whose value this tick moved too fast; ``ages_s`` and
        ``t_s`` in plant seconds. Each is counted once per sample.

        The plant's rates are asked only when a value moved by more than ``s`` forward in
        time: the bound is never below ``s`` then, so within it a value is taken whatever
        the rates (at 1 kHz nearly every tick: the rates cost most of the check)."""
        all_values, all_ages = values.tolist(), ages_s.tolist()
        value = [all_values[i] for i in self._checked]
        bounds: list[float] | None = None
        asked = False
        too_fast = []
        for i, v, state in zip(self._checked, value, self._state_of, strict=True):
            sampled_s = t_s - all_ages[i]
            if not (math.isfinite(v) and math.isfinite(sampled_s)):
                continue
            taken = self._taken[i]
            if math.isfinite(taken):
                elapsed_s = sampled_s - self._taken_at_s[i]
                share = SLACK_SHARE * abs(taken)
                moved = abs(v - taken)
                if not (elapsed_s >= 0.0 and moved <= share + SLACK_FLOOR):
                    if not asked:
                        bounds, asked = self._bounds(all_values, value), True
                    # an unbounded rate (inf) over no time is NaN: judged not too fast
                    allowed = math.nan if bounds is None else bounds[state] * elapsed_s
                    if moved > allowed + share + SLACK_FLOOR:
                        too_fast.append(i)
                        if self._refused_at_s[i] != sampled_s:
                            self.refused += 1
                            self._refused_at_s[i] = sampled_s
                        continue
            self._taken[i], self._taken_at_s[i] = v, sampled_s
        return too_fast

    def _bounds(self, all_values: list[float], value: list[float]) -> list[float] | None:
        """Each state's largest rate at the measured speeds and torques; None without every
        torque (then no speed is judged)."""
        u = [all_values[i] if i >= 0 else math.nan for i in self._input_at]
        if not all(map(math.isfinite, u)):
            return None
        x = self._x.copy()
        x[self._states_at] = [v if math.isfinite(v) else 0.0 for v in value]
        return self._plant.max_rates(x, np.array(u)).tolist()
