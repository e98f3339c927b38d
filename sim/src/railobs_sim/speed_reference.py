"""The reference a scenario's slip and slide control acts on (docs/model.md sec. 9.3).

A reference is a vehicle speed and each controlled wheel's circumferential speed, with
whether the speed may be trusted now. Three sources, chosen by a scenario's
``[command.reference] source``:

- ``truth``: the plant's true speeds (the ideal);
- ``estimates``: what the gateway publishes, as a controller on the vehicle reads it: the
  scenario's default observer (or the one named) stepped at its rate on the sensors'
  samples as they arrive, with their ages, its outputs rounded to the shipped bus's
  resolution;
- ``fastest-axle`` (braking) / ``slowest-axle`` (traction): the practice of simple wheel
  slide protection and anti-slip systems: the axle turning fastest (slowest), measured by
  its speed sensor (filtered), no slower (faster) than the last reference less (plus) a
  deceleration (acceleration) limit.

When the estimates are not valid the controller falls back as the scenario says: ``hold``
keeps each axle's command factor where it is; ``fastest-axle`` acts on the fastest-axle
reference until the estimates are valid again, falling from the last valid estimate (not
from where the fastest axle alone would have taken it), as the controller on the gateway's
frames does (:mod:`railobs_sim.brake_controller`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from railobs.arrays import FloatArray
from railobs.canbus.mapping import shipped_mapping
from railobs.observers import Estimate, build_observer
from railobs.observers.uncertainty import running_mean_weight
from railobs.plants import PLANTS
from railobs_sim.controllers import (
    LimitedAxleSpeed,
    Reading,
    Reference,
    ReferenceSettings,
    Source,
    TruthReference,
    wheel_radius_m,
)
from railobs_sim.live_sensors import LiveSensors

if TYPE_CHECKING:
    from railobs_sim.scenario import Scenario
    from railobs_sim.stepper import PlantStepper

ESTIMATE_SEED_OFFSET = 7919
"""The in-loop sensors' noise is drawn apart from the recorded run's (its seed plus this)."""


@dataclass
class _Sampled:
    """A channel's latest sample as the bus would deliver it."""

    rate_hz: float
    index: int = -1
    value: float = math.nan
    time_s: float = -math.inf


class _BusView:
    """Each sensor channel's latest sample and its age, as frames at their cycle times give
    them (no transmission delay)."""

    def __init__(self, scenario: Scenario, stepper: PlantStepper, names: tuple[str, ...]) -> None:
        seed = scenario.settings.scenario.seed + ESTIMATE_SEED_OFFSET
        self._sensors = LiveSensors(scenario, stepper, np.random.default_rng(seed))
        rates = _sample_rates(scenario)
        self._channels = {
            name: _Sampled(rates[self._sensors.kind_of(name)])
            for name in names
            if name in self._sensors.channels
        }

    def record_step(self) -> None:
        self._sensors.record_step()

    def latest(self, t_s: float, names: tuple[str, ...]) -> tuple[FloatArray, FloatArray]:
        """The values of ``names`` and their ages at ``t_s`` (NaN and inf where never seen)."""
        values, ages = np.full(len(names), np.nan), np.full(len(names), np.inf)
        for k, name in enumerate(names):
            channel = self._channels.get(name)
            if channel is None:
                continue
            index = math.floor(t_s * channel.rate_hz + 1e-9)
            if index > channel.index:
                channel.index, channel.time_s = index, index / channel.rate_hz
                channel.value = self._sensors.sample(channel.time_s, [name])[name]
            if math.isfinite(channel.value):
                values[k], ages[k] = channel.value, t_s - channel.time_s
        return values, ages


def _sample_rates(scenario: Scenario) -> dict[str, float]:
    sensors = scenario.settings.sensors
    return {
        "encoder": sensors.wheel_encoder.sample_rate_hz,
        "input": sensors.torque.sample_rate_hz,
        "accelerometer": sensors.accelerometer.sample_rate_hz,
        "radar": sensors.radar.sample_rate_hz,
        "force": sensors.force.sample_rate_hz,
    }


class AxleReference:
    """The fastest (braking) or slowest (traction) axle's measured speed, rate-limited; each
    axle's speed low-pass filtered over ``wheel_filter_s`` first, as a slide protection's
    speed processing does (raw, an encoder's count quantum over a control period reads as a
    deceleration of several m/s^2)."""

    def __init__(
        self, scenario: Scenario, stepper: PlantStepper, settings: ReferenceSettings, braking: bool
    ) -> None:
        plant = scenario.plant
        self._names = tuple(plant.state_names[i] for i in plant.channels.wheel_states)
        self._bus = _BusView(scenario, stepper, self._names)
        self._radius = wheel_radius_m(plant)
        self._speed = LimitedAxleSpeed(settings.deceleration_limit_mps2, braking=braking)
        self._source = Source.FASTEST_AXLE if braking else Source.SLOWEST_AXLE
        self._filter_s = settings.wheel_filter_s
        self._wheels: FloatArray | None = None
        self.log: list[tuple[float, float]] = []
        """Every reference speed it gave, ``(t_s, speed_mps)``."""

    def read(self, t_s: float, x: FloatArray) -> Reading:
        del x
        omega, _ = self._bus.latest(t_s, self._names)
        sampled = self._radius * omega
        if not np.isfinite(sampled).any():
            return Reading(math.nan, sampled, False, self._source)
        last = self._speed.last
        if self._wheels is None or last is None:
            self._wheels = sampled
        else:
            weight = running_mean_weight(t_s - last[0], self._filter_s)
            self._wheels = np.where(
                np.isfinite(sampled), self._wheels + weight * (sampled - self._wheels), self._wheels
            )
        chosen = self._speed(t_s, self._wheels)
        self.log.append((t_s, chosen))
        return Reading(chosen, self._wheels, True, self._source)

    def hold(self, t_s: float, speed_mps: float) -> None:
        """Fall from ``speed_mps`` next, not from this reference's own last speed: a trusted
        speed taken meanwhile (the estimates while they are valid)."""
        self._speed.hold(t_s, speed_mps)

    def record_step(self) -> None:
        self._bus.record_step()


class EstimatedReference:
    """The observer's published estimates, stepped at its rate inside the simulation."""

    def __init__(
        self, scenario: Scenario, stepper: PlantStepper, settings: ReferenceSettings
    ) -> None:
        from railobs_sim.observer_settings import observer_settings

        plant = scenario.plant
        name = settings.observer or PLANTS[plant.name].default_observer
        self.observer = build_observer(
            name,
            scenario.observer_plant,
            settings=observer_settings(scenario, settings.rate_hz),
            tuning=None,
            initial_speed_mps=scenario.observer_initial_speed_mps(),
            initial_mu0=scenario.observer_initial_mu0(),
        )
        o = self.observer
        self._bus = _BusView(scenario, stepper, (*o.input_names, *o.measurement_names))
        self._stepper = stepper
        self._period_s = 1.0 / settings.rate_hz
        self._next_tick_s = self._period_s
        wheels = tuple(plant.state_names[i] for i in plant.channels.wheel_states)
        self._speed_index = o.estimate_names.index("reference_speed_mps")
        self._wheel_index = [o.estimate_names.index(w) for w in wheels]
        self._radius = wheel_radius_m(plant)
        self._step = _published_resolution(plant.name, ("reference_speed_mps", *wheels))
        self._fallback = (
            AxleReference(scenario, stepper, settings, braking=True)
            if settings.fallback == "fastest-axle"
            else None
        )
        self.log: list[Estimate] = []
        """Every estimate the observer gave, in order."""

    def record_step(self) -> None:
        self._bus.record_step()
        if self._fallback is not None:
            self._fallback.record_step()
        o = self.observer
        while self._next_tick_s <= self._stepper.t_s + 1e-9:
            t = self._next_tick_s
            inputs, input_ages = self._bus.latest(t, o.input_names)
            measured, measured_ages = self._bus.latest(t, o.measurement_names)
            self.log.append(o.step(t, inputs, input_ages, measured, measured_ages))
            self._next_tick_s += self._period_s

    def read(self, t_s: float, x: FloatArray) -> Reading:
        fallback = None if self._fallback is None else self._fallback.read(t_s, x)
        if not self.log or not self.log[-1].valid[self._speed_index]:
            if fallback is not None:
                return fallback
            return Reading(
                math.nan, np.full(len(self._wheel_index), math.nan), False, Source.ESTIMATES
            )
        latest = self.log[-1]
        speed_step, wheel_step = self._step[0], np.array(self._step[1:])
        speed = round(float(latest.values[self._speed_index]) / speed_step) * speed_step
        omega = np.round(latest.values[self._wheel_index] / wheel_step) * wheel_step
        if self._fallback is not None:
            self._fallback.hold(t_s, speed)
        return Reading(speed, self._radius * omega, True, Source.ESTIMATES)


def _published_resolution(plant: str, channels: tuple[str, ...]) -> tuple[float, ...]:
    """Each estimate's step on the shipped bus (its signal's scale)."""
    mapping = shipped_mapping()
    outputs = mapping.plants[plant].outputs
    steps = []
    for channel in channels:
        frame, signal = outputs[channel]
        steps.append(
            float(mapping.database.get_message_by_name(frame).get_signal_by_name(signal).scale)
        )
    return tuple(steps)


def build_reference(scenario: Scenario, stepper: PlantStepper) -> Reference:
    """The reference the scenario's ``[command.reference]`` names."""
    settings = scenario.settings.command.reference
    if settings.source == "truth":
        return TruthReference(scenario.plant)
    if settings.source == "estimates":
        return EstimatedReference(scenario, stepper, settings)
    return AxleReference(scenario, stepper, settings, braking=settings.source == "fastest-axle")
