"""The sensor models of :mod:`railobs_sim.sensors`, sampled one instant at a time.

The rig emulator cannot wait for a whole run: it samples each channel when
its frame is due, from the plant's recent steps. The models are the offline
ones: encoders count pulses over their window (the wheel angle integrated
exactly over the piecewise-linear speed between steps), other channels take
the value at that instant (states interpolated linearly, inputs held), and
every channel gets its noise and is rounded to its resolution. The noise
draws differ from an offline run's, not their statistics.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from railobs.arrays import FloatArray
from railobs.plants.channels import sensors_of
from railobs_sim.scenario import Scenario
from railobs_sim.sensors import EncoderSettings
from railobs_sim.stepper import PlantStepper


@dataclass(frozen=True)
class _StepPoint:
    time_s: float
    state: FloatArray
    input: FloatArray
    """The input held from this point to the next."""
    angle_rad: FloatArray
    """Each state's integral from the start (meaningful for the angular speeds)."""


@dataclass(frozen=True)
class _Channel:
    kind: str  # "encoder", "input", "force", "accelerometer" or "radar"
    index: int
    noise: float
    resolution: float
    encoder: EncoderSettings | None = None


class LiveSensors:
    """Every sensor channel of a scenario's plant, sampled at instants that do not go back."""

    def __init__(self, scenario: Scenario, stepper: PlantStepper, rng: np.random.Generator) -> None:
        self._scenario = scenario
        self._stepper = stepper
        self._rng = rng
        plant = scenario.plant
        sensors = scenario.settings.sensors
        channels: dict[str, _Channel] = {}
        for sensor in sensors_of(plant):
            if sensor.kind in ("wheel-encoder", "reference-encoder"):
                encoder = sensors.encoder(sensor.kind)
                channels[sensor.channel] = _Channel(
                    "encoder", sensor.index, encoder.noise_radps, encoder.resolution_radps, encoder
                )
            elif sensor.kind == "torque":
                t = sensors.torque
                channels[sensor.channel] = _Channel(
                    "input", sensor.index, t.noise_nm, t.resolution_nm
                )
            elif sensor.kind == "pressure":
                p = sensors.pressure
                channels[sensor.channel] = _Channel(
                    "input", sensor.index, p.noise_bar, p.resolution_bar
                )
            elif sensor.kind == "accelerometer":
                a = sensors.accelerometer
                if a.present:
                    channels[sensor.channel] = _Channel(
                        "accelerometer", sensor.index, a.noise_mps2, a.resolution_mps2
                    )
            elif sensor.kind == "radar":
                if sensors.radar.present:
                    channels[sensor.channel] = _Channel(
                        "radar", sensor.index, 0.0, sensors.radar.resolution_mps
                    )
            else:
                f = sensors.force
                channels[sensor.channel] = _Channel(
                    "force", sensor.index, f.noise_n, f.resolution_n
                )
        self.channels = channels
        self._bias_mps2 = sensors.accelerometer.bias_mps2
        self._last_sampled_s: dict[str, float] = {}
        self._dropout_until_s = -math.inf
        self._phase = {name: rng.uniform(0.0, 2.0 * math.pi) for name in channels}
        window = max((c.encoder.window_s for c in channels.values() if c.encoder), default=0.0)
        self._keep_s = window + 2.0 * stepper.step_s
        zero = np.zeros_like(stepper.x)
        self._history: deque[_StepPoint] = deque(
            [_StepPoint(stepper.t_s, stepper.x, stepper.applied_input(), zero)]
        )

    def record_step(self) -> None:
        """Take in the step the plant just made; call after every :meth:`PlantStepper.step`."""
        last = self._history[-1]
        stepper = self._stepper
        h = stepper.t_s - last.time_s
        angle = last.angle_rad + 0.5 * h * (last.state + stepper.x)
        self._history[-1] = _StepPoint(
            last.time_s, last.state, stepper.last_step_input, last.angle_rad
        )
        self._history.append(_StepPoint(stepper.t_s, stepper.x, stepper.applied_input(), angle))
        while len(self._history) > 2 and self._history[1].time_s < stepper.t_s - self._keep_s:
            self._history.popleft()

    def kind_of(self, name: str) -> str:
        """What channel ``name`` is sampled as: ``encoder``, ``input``, ``force``, ..."""
        return self.channels[name].kind

    def sample(self, t_s: float, names: Iterable[str]) -> dict[str, float]:
        """The channels ``names`` as their sensors report them at ``t_s`` (not past the plant)."""
        return {name: self._measure(name, t_s) for name in names}

    def _measure(self, name: str, t_s: float) -> float:
        channel = self.channels[name]
        if channel.kind == "encoder":
            assert channel.encoder is not None
            value = self._encoder(name, channel.index, channel.encoder, t_s)
        elif channel.kind == "input":
            value = float(self._segment(t_s)[0].input[channel.index])
        elif channel.kind == "accelerometer":
            value = self._acceleration(name, channel.index, t_s)
        elif channel.kind == "radar":
            value = self._radar(name, channel.index, t_s)
        else:
            value = self._force(channel.index, t_s)
        if math.isnan(value):  # a radar's dropout: no reading
            return value
        if channel.noise > 0:
            value += float(self._rng.normal(0.0, channel.noise))
        return round(value / channel.resolution) * channel.resolution

    def _segment(self, t_s: float) -> tuple[_StepPoint, _StepPoint | None]:
        """The step point at or before ``t_s`` and the one after it (None at the newest)."""
        points = self._history
        for k in range(len(points) - 1, -1, -1):
            if points[k].time_s <= t_s + 1e-12:
                return points[k], points[k + 1] if k + 1 < len(points) else None
        return points[0], points[1] if len(points) > 1 else None

    def _state(self, t_s: float) -> FloatArray:
        before, after = self._segment(t_s)
        if after is None:
            return before.state
        share = (t_s - before.time_s) / (after.time_s - before.time_s)
        return before.state + share * (after.state - before.state)

    def _angle(self, index: int, t_s: float) -> float:
        """The integral of state ``index`` up to ``t_s``; before the start, at the initial speed."""
        first = self._history[0]
        if t_s < first.time_s:
            return float(first.angle_rad[index] + first.state[index] * (t_s - first.time_s))
        before, after = self._segment(t_s)
        tau = t_s - before.time_s
        w0 = float(before.state[index])
        if after is None:
            return float(before.angle_rad[index]) + w0 * tau
        h = after.time_s - before.time_s
        slope = (float(after.state[index]) - w0) / h
        return float(before.angle_rad[index]) + w0 * tau + 0.5 * slope * tau * tau

    def _encoder(self, name: str, index: int, encoder: EncoderSettings, t_s: float) -> float:
        pulses_per_rad = encoder.pulses_per_rev / (2.0 * math.pi)
        phase = self._phase[name]
        now = math.floor((self._angle(index, t_s) + phase) * pulses_per_rad)
        then = math.floor((self._angle(index, t_s - encoder.window_s) + phase) * pulses_per_rad)
        return (now - then) / (pulses_per_rad * encoder.window_s)

    def _since_last_s(self, name: str, t_s: float) -> float:
        last = self._last_sampled_s.get(name, t_s)
        self._last_sampled_s[name] = t_s
        return max(t_s - last, 0.0)

    def _acceleration(self, name: str, index: int, t_s: float) -> float:
        """``dv/dt`` over the step ``t_s`` lies in, plus the grade's pull there, plus the
        bias, a random walk."""
        before, after = self._segment(t_s)
        if after is None and len(self._history) > 1:
            before, after = self._history[-2], self._history[-1]
        slope = (
            0.0
            if after is None
            else float(after.state[index] - before.state[index]) / (after.time_s - before.time_s)
        )
        drift = self._scenario.settings.sensors.accelerometer.bias_drift_mps2
        self._bias_mps2 += (
            drift * math.sqrt(self._since_last_s(name, t_s)) * float(self._rng.normal())
        )
        pull = float(self._scenario.plant.grade_pull_mps2(self._state(t_s)))
        return slope + pull + self._bias_mps2

    def _radar(self, name: str, index: int, t_s: float) -> float:
        """The ground speed with noise in proportion to it; NaN over a dropout (a Poisson
        process of them)."""
        radar = self._scenario.settings.sensors.radar
        since = self._since_last_s(name, t_s)
        if t_s < self._dropout_until_s:
            return math.nan
        if self._rng.uniform() < radar.dropouts_per_s * since:
            self._dropout_until_s = t_s + radar.dropout_s
            return math.nan
        speed = float(self._state(t_s)[index])
        spread = radar.noise_share * abs(speed) + radar.noise_floor_mps
        return speed + spread * float(self._rng.normal())

    def _force(self, index: int, t_s: float) -> float:
        plant = self._scenario.plant
        contacts = len(plant.contact_names)
        state, mu0 = self._state(t_s)[None, :], self._stepper.mu0_at(t_s)[None, :]
        if index >= contacts:
            return float(plant.normal_force_n(state, mu0)[0, index - contacts])
        return float(plant.creep_force_n(state, mu0)[0, index])
