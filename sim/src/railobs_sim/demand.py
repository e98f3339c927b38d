"""The demand source: a scenario's demand profiles, through its controllers, into plant inputs."""

from __future__ import annotations

import numpy as np

from railobs.arrays import FloatArray
from railobs_sim.controllers import ReadhesionController
from railobs_sim.scenario import Scenario


class DemandSource:
    """``u(t, x)``: the demands at ``t``, limited and slip-controlled on the true state ``x``.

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
        self.period_s = (
            scenario.settings.simulation.step_s
            if command.readhesion is None
            else command.readhesion.period_s
        )

    def __call__(self, t_s: float, x: FloatArray) -> FloatArray:
        plant = self._scenario.plant
        demand: FloatArray = np.array(
            [profile(t_s) for profile in self._scenario.demands], dtype=float
        )
        u = demand[list(self._channels.input_demand)]
        controlled = list(self._channels.controlled_inputs)
        wheel_speed = plant.wheel_speed_mps(x)
        if self._limiter is not None:
            u[controlled] *= self._limiter.scale(u[controlled], wheel_speed)
        if self._readhesion is not None:
            slip = wheel_speed - float(plant.reference_speed_mps(x))
            # Torque channels drive when positive; a brake-pressure channel always brakes.
            direction = (
                np.sign(u[controlled])
                if self._channels.torque_controlled
                else np.full(len(controlled), -1.0)
            )
            u[controlled] *= self._readhesion.update(slip, direction)
        return np.asarray(u, dtype=float)
