"""The demand source: a scenario's demand profiles, through its controllers, into plant inputs."""

from __future__ import annotations

import numpy as np

from railobs.arrays import FloatArray
from railobs_sim.controllers import ReadhesionController, Reference, Source, TruthReference
from railobs_sim.scenario import Scenario


class DemandSource:
    """``u(t, x)``: the demands at ``t``, limited and slip-controlled on a reference: the true
    state ``x`` unless another is given (:meth:`use_reference`).

    Call it once per :attr:`period_s`; the slip/slide control keeps state
    between calls.
    """

    def __init__(self, scenario: Scenario) -> None:
        self._scenario = scenario
        self._channels = scenario.plant.channels
        command = scenario.settings.command
        self._limiter = command.speed_limiter
        self._readhesion = (
            None
            if command.readhesion is None
            else ReadhesionController(command.readhesion, len(self._channels.controlled_inputs))
        )
        self.reference: Reference = TruthReference(scenario.plant)
        self._reading_source: Source | None = None
        """The reference of the last valid reading the slip control acted on."""
        self._limit = np.ones(len(self._channels.controlled_inputs))
        self.period_s = (
            scenario.settings.simulation.step_s
            if command.readhesion is None
            else command.readhesion.period_s
        )

    def __call__(self, t_s: float, x: FloatArray) -> FloatArray:
        """The plant inputs at ``t_s``; ``x`` is the true state, which only a ``truth``
        reference reads."""
        demand: FloatArray = np.array(
            [profile(t_s) for profile in self._scenario.demands], dtype=float
        )
        u = demand[list(self._channels.input_demand)]
        controlled = list(self._channels.controlled_inputs)
        reading = self.reference.read(t_s, x)
        if self._limiter is not None:
            if reading.valid:  # else held where it was
                self._limit = self._limiter.scale(u[controlled], reading.wheel_speed_mps)
            u[controlled] *= self._limit
        if self._readhesion is not None:
            # Torque channels drive when positive; a brake-pressure channel always brakes.
            direction = (
                np.sign(u[controlled])
                if self._channels.torque_controlled
                else np.full(len(controlled), -1.0)
            )
            # A slip rate only between two readings of one reference, each valid.
            source = reading.source if reading.valid else None
            if source is None or source is not self._reading_source:
                self._readhesion.new_reference()
            self._reading_source = source
            if reading.valid:
                slip = reading.wheel_speed_mps - reading.speed_mps
                factor = self._readhesion.update(slip, direction, reading.speed_mps)
            else:  # nothing to act on: each axle's command factor held where it is
                factor = self._readhesion.factor
            u[controlled] *= factor
        return np.asarray(u, dtype=float)
