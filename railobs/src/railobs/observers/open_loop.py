"""``open-loop``: the plant model run on the inputs alone, without feedback.

Paper 2's "optimised model" row: the baseline every observer must beat. It
integrates the plant's equations with the measured inputs from the believed
initial speed and friction, by the same L-stable ROS2 step as the simulator,
and never looks at a measurement, so it cannot say how far it has drifted:
its standard deviations are ``inf`` and nothing it estimates is ever valid.
"""

from __future__ import annotations

import numpy as np

from railobs.arrays import FloatArray
from railobs.integrate import ros2_step
from railobs.observers.adhesion import with_adhesion
from railobs.observers.base import Observer, ObserverSettings
from railobs.plants.base import Plant


class OpenLoop(Observer):
    """Any plant, integrated on its inputs."""

    name = "open-loop"
    measurement_names = ()
    snapshot_attributes = ("x",)

    def __init__(
        self, settings: ObserverSettings, plant: Plant, initial_speed_mps: float, initial_mu0: float
    ) -> None:
        self.input_names = plant.input_names
        own = (
            *plant.state_names,
            *(f"creep_force_{contact}_n" for contact in plant.contact_names),
            "reference_speed_mps",
        )
        self.estimate_names = with_adhesion(own)
        self._own_count = len(own)
        super().__init__(settings)
        self.plant = plant
        self.x = plant.initial_state(initial_speed_mps)
        self.mu0 = np.full(len(plant.contact_names), initial_mu0)

    def _predict(self, dt_s: float, inputs: FloatArray) -> None:
        plant, mu0 = self.plant, self.mu0
        self.x = ros2_step(
            lambda x: plant.derivative(x, inputs, mu0),
            lambda x: plant.linearise(x, inputs, mu0),
            self.x,
            dt_s,
        )

    def _correct(self, measurements: FloatArray, usable: np.ndarray) -> tuple[FloatArray, float]:
        return np.empty(0), float("nan")

    def _estimates(self) -> FloatArray:
        return np.concatenate(
            (
                self.x,
                self.plant.creep_force_n(self.x, self.mu0),
                [float(self.plant.reference_speed_mps(self.x))],
            )
        )

    def _normal_forces_n(self) -> FloatArray:
        return np.asarray(self.plant.normal_force_n(self.x, self.mu0), dtype=float)

    def _std(self) -> FloatArray:
        return np.full(self._own_count, np.inf)


def build(
    settings: ObserverSettings,
    plant: Plant,
    tuning: None,
    initial_speed_mps: float,
    initial_mu0: float,
) -> OpenLoop:
    """The registry's constructor (see :mod:`railobs.observers`); it has nothing to tune."""
    del tuning
    return OpenLoop(settings, plant, initial_speed_mps, initial_mu0)
