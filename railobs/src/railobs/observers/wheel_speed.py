"""``wheel-speed``: the naive vehicle speed, the wheel's circumferential speed ``R omega``.

Paper 3's point of comparison: right while the wheels roll, wrong by the
whole slip velocity while they slip or slide. It holds its last value
while the wheel speed is missing. It cannot tell rolling from sliding, so
its vehicle speed's standard deviation is ``inf`` (never valid); the wheel
speed's is the running RMS of its change from one sample to the next (a held
sample is no change: counted, it would hide most of the encoder's error when the
observer runs faster than the encoder samples).
"""

from __future__ import annotations

import math

import numpy as np

from railobs.arrays import FloatArray
from railobs.observers.base import Observer, ObserverSettings
from railobs.observers.uncertainty import Spread
from railobs.plants.base import Plant
from railobs.plants.locomotive import LocomotivePlant


class WheelSpeed(Observer):
    name = "wheel-speed"
    input_names = ()
    measurement_names = ("omega_wheel_radps",)
    estimate_names = ("omega_wheel_radps", "vehicle_speed_mps", "reference_speed_mps")
    snapshot_attributes = ("omega", "_spread.mean_square")

    def __init__(
        self, settings: ObserverSettings, wheel_radius_m: float, initial_speed_mps: float
    ) -> None:
        super().__init__(settings)
        self._radius = wheel_radius_m
        self.omega = initial_speed_mps / wheel_radius_m
        uncertainty = settings.uncertainty
        self._spread = Spread(
            np.array([uncertainty.speed_std_floor_mps / wheel_radius_m]),
            uncertainty.running_rms_time_s,
        )

    def _predict(self, dt_s: float, inputs: FloatArray) -> None:
        """Nothing to predict: the last wheel speed stands."""

    def _correct(self, measurements: FloatArray, usable: np.ndarray) -> tuple[FloatArray, float]:
        innovation = np.array([float(measurements[0]) - self.omega])
        self.omega = float(measurements[0])
        gap_s = self.sample_gap_s(0)
        if not math.isnan(gap_s):
            self._spread.update(innovation, usable, gap_s)
        return innovation, float("nan")

    def _std(self) -> FloatArray:
        omega = math.sqrt(self._spread.mean_square[0])
        return np.array([omega, np.inf, np.inf])

    def _estimates(self) -> FloatArray:
        speed = self._radius * self.omega
        return np.array([self.omega, speed, speed])


def build(
    settings: ObserverSettings,
    plant: Plant,
    tuning: None,
    initial_speed_mps: float,
    initial_mu0: float,
) -> WheelSpeed:
    """The registry's constructor (see :mod:`railobs.observers`)."""
    del tuning, initial_mu0
    if not isinstance(plant, LocomotivePlant):
        raise TypeError("wheel-speed is the locomotive's naive baseline (plant C) only")
    return WheelSpeed(settings, plant.params.wheel_radius_m, initial_speed_mps)
