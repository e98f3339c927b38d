"""The plant advanced one fixed step at a time: what the offline runner and the rig emulator share.

Each step integrates the plant with the L-stable ROS2 method over the
scenario's ``step_s``, with the track friction at the step's midpoint (in time,
or in distance: the reference's travelled distance, integrated by the
trapezoidal rule step by step), halved
where ROS2's error estimate on a speed exceeds
``simulation.speed_tolerance + simulation.speed_tolerance_rel * |speed|``
(a wheel re-adhering after a slide is stiff enough to make a 5 ms step chatter
around the creep curve's peak, recording creep forces the speeds do not follow). The
commands are computed at the controller period and held: from the scenario's
demands and controllers, or, on a closed-loop rig, whatever was last set with
:meth:`PlantStepper.command`.
"""

from __future__ import annotations

import numpy as np

from railobs.arrays import FloatArray
from railobs.integrate import ros2_controlled_step
from railobs_sim.demand import DemandSource
from railobs_sim.scenario import Scenario


class SimulationError(RuntimeError):
    """The plant left the range its model holds in (a state went non-finite)."""


class PlantStepper:
    def __init__(self, scenario: Scenario) -> None:
        self._scenario = scenario
        self.plant = scenario.plant
        self.step_s = scenario.settings.simulation.step_s
        self._source = DemandSource(scenario)
        self._steps_per_command = max(1, round(self._source.period_s / self.step_s))
        self._external: FloatArray | None = None
        self._steps = 0
        simulation = scenario.settings.simulation
        speeds = np.array([name.endswith(("_radps", "_mps")) for name in self.plant.state_names])
        absolute = np.where(speeds, simulation.speed_tolerance, np.inf)
        relative = np.where(speeds, simulation.speed_tolerance_rel, 0.0)

        def tolerance(x: FloatArray) -> FloatArray:
            return np.asarray(absolute + relative * np.abs(x), dtype=float)

        self._tolerance = tolerance
        self.parts = 0
        """Parts the steps so far took (as many as steps where no step was halved)."""
        self.x: FloatArray = self.plant.initial_state(scenario.settings.initial.speed_mps)
        self.distance_m = 0.0
        """How far the reference (roller surface, vehicle) has travelled since the start."""
        self.u: FloatArray = self._source(0.0, self.x)
        self.last_step_input: FloatArray = self.applied_input()
        """The input the plant saw over the last step."""

    @property
    def t_s(self) -> float:
        return self._steps * self.step_s

    def command(self, u: FloatArray) -> None:
        """Take the plant inputs from here on from ``u`` (a closed-loop rig), not the scenario."""
        self._external = np.asarray(u, dtype=float)

    @property
    def demand_source(self) -> DemandSource:
        """The scenario's demands through its controllers (whose reference may be replaced)."""
        return self._source

    def applied_input(self) -> FloatArray:
        return self.plant.applied_input(self.x, self.u)

    def mu0_at(self, t_s: float) -> FloatArray:
        """Each contact's track friction at ``t_s``, from the last step on at its speed."""
        ahead_m = float(self.plant.reference_speed_mps(self.x)) * (t_s - self.t_s)
        return self._scenario.track.mu0(t_s, self.distance_m + ahead_m)

    def standstill(self) -> bool:
        simulation = self._scenario.settings.simulation
        return simulation.stop_at_standstill and (
            float(self.plant.reference_speed_mps(self.x)) < simulation.standstill_speed_mps
        )

    def step(self) -> None:
        """Advance by one step, raising :class:`SimulationError` if the state goes non-finite."""
        t = self.t_s
        if self._steps % self._steps_per_command == 0:
            if self._external is not None:
                self.u = self._external
            elif self._steps > 0:
                # the first period's command was taken at construction: the slip control
                # advances once per period
                self.u = self._source(t, self.x)
        u = self.u
        self.last_step_input = self.plant.applied_input(self.x, u)
        mu0 = self.mu0_at(t + 0.5 * self.step_s)
        plant = self.plant

        def derivative(state: FloatArray) -> FloatArray:
            return plant.derivative(state, u, mu0)

        def linearise(state: FloatArray) -> tuple[FloatArray, FloatArray]:
            return plant.linearise(state, u, mu0)

        x, parts = ros2_controlled_step(derivative, linearise, self.x, self.step_s, self._tolerance)
        self.parts += parts
        if not np.isfinite(x).all():
            raise SimulationError(
                f"{self._scenario.source}: the plant state went non-finite "
                f"at t = {t + self.step_s:.4f} s"
            )
        speeds_mps = plant.reference_speed_mps(self.x) + plant.reference_speed_mps(x)
        self.distance_m += 0.5 * float(speeds_mps) * self.step_s
        self.x = x
        self._steps += 1
        self._source.reference.record_step()
