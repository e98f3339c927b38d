"""Sensor models: what the rig's sensors report, as the CAN frames would carry it.

- Speeds come from incremental encoders: the pulse count over a window
  ``T_w`` gives ``omega = 2 pi dN / (N_ppr T_w)``, quantised at
  ``2 pi / (N_ppr T_w)`` and late by ``T_w / 2``.
- Torques, pressures and forces are sampled values.
- A body accelerometer (optional) reads the specific force along the track,
  ``dv/dt + g sin(grade) + b + n``, its bias ``b`` drifting as a random walk from its
  initial value.
- A Doppler radar (optional) reads the ground speed with noise in proportion to it, and
  drops out for a while now and then (its dropouts a Poisson process).

Each channel then gets additive white noise and is rounded to the resolution
of its CAN signal, at its own sample rate (the frame's cycle time).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from railobs.arrays import FloatArray
from railobs.config import bounds
from railobs.plants.channels import Sensor, SensorKind
from railobs.runfile import Measurement

BIAS_NAME = "accelerometer_bias_mps2"


@dataclass(frozen=True)
class EncoderSettings:
    pulses_per_rev: int = field(default=4096, metadata=bounds(ge=1))
    window_s: float = field(default=0.004, metadata=bounds(gt=0, le=1))
    sample_rate_hz: float = field(default=500.0, metadata=bounds(gt=0))
    noise_radps: float = field(default=0.0, metadata=bounds(ge=0))
    resolution_radps: float = field(default=0.001, metadata=bounds(gt=0))


@dataclass(frozen=True)
class TorqueSensorSettings:
    sample_rate_hz: float = field(default=500.0, metadata=bounds(gt=0))
    noise_nm: float = field(default=0.0, metadata=bounds(ge=0))
    resolution_nm: float = field(default=0.01, metadata=bounds(gt=0))


@dataclass(frozen=True)
class PressureSensorSettings:
    sample_rate_hz: float = field(default=100.0, metadata=bounds(gt=0))
    noise_bar: float = field(default=0.0, metadata=bounds(ge=0))
    resolution_bar: float = field(default=0.01, metadata=bounds(gt=0))


@dataclass(frozen=True)
class ForceSensorSettings:
    sample_rate_hz: float = field(default=100.0, metadata=bounds(gt=0))
    noise_n: float = field(default=0.0, metadata=bounds(ge=0))
    resolution_n: float = field(default=0.1, metadata=bounds(gt=0))


@dataclass(frozen=True)
class AccelerometerSettings:
    """A longitudinal accelerometer on the body (docs/model.md sec. 9.2)."""

    present: bool = False
    sample_rate_hz: float = field(default=100.0, metadata=bounds(gt=0))
    bias_mps2: float = field(default=0.0, metadata=bounds(ge=-0.5, le=0.5))
    """The bias at the start (**assumed** within +-0.05 m/s^2 for a MEMS sensor)."""
    bias_drift_mps2: float = field(default=0.002, metadata=bounds(ge=0))
    """The bias's random walk, m/s^2 per sqrt(s): it drifts slowly."""
    noise_mps2: float = field(default=0.02, metadata=bounds(ge=0))
    resolution_mps2: float = field(default=0.001, metadata=bounds(gt=0))


@dataclass(frozen=True)
class RadarSettings:
    """A Doppler radar's ground speed (docs/model.md sec. 9.2)."""

    present: bool = False
    sample_rate_hz: float = field(default=20.0, metadata=bounds(gt=0))
    noise_share: float = field(default=0.005, metadata=bounds(ge=0, le=0.5))
    """The noise's standard deviation as a share of the speed (**assumed** 0.5 %)."""
    noise_floor_mps: float = field(default=0.02, metadata=bounds(ge=0))
    dropouts_per_s: float = field(default=0.05, metadata=bounds(ge=0))
    """How often it drops out (**assumed**: once in 20 s over a contaminated rail)."""
    dropout_s: float = field(default=2.0, metadata=bounds(ge=0))
    """How long each dropout lasts."""
    resolution_mps: float = field(default=0.01, metadata=bounds(gt=0))


@dataclass(frozen=True)
class Sensors:
    """The sensor models of a scenario; ``reference_encoder`` is the roller's."""

    wheel_encoder: EncoderSettings = field(default_factory=EncoderSettings)
    reference_encoder: EncoderSettings = field(default_factory=EncoderSettings)
    torque: TorqueSensorSettings = field(default_factory=TorqueSensorSettings)
    pressure: PressureSensorSettings = field(default_factory=PressureSensorSettings)
    force: ForceSensorSettings = field(default_factory=ForceSensorSettings)
    accelerometer: AccelerometerSettings = field(default_factory=AccelerometerSettings)
    radar: RadarSettings = field(default_factory=RadarSettings)

    def encoder(self, kind: SensorKind) -> EncoderSettings:
        """The encoder model of a ``wheel-encoder`` or ``reference-encoder`` channel."""
        return self.wheel_encoder if kind == "wheel-encoder" else self.reference_encoder

    def sample_rates_hz(self) -> dict[str, float]:
        """Each sensor's sample rate, by its scenario key."""
        return {
            "sensors.wheel_encoder": self.wheel_encoder.sample_rate_hz,
            "sensors.reference_encoder": self.reference_encoder.sample_rate_hz,
            "sensors.torque": self.torque.sample_rate_hz,
            "sensors.pressure": self.pressure.sample_rate_hz,
            "sensors.force": self.force.sample_rate_hz,
            "sensors.accelerometer": self.accelerometer.sample_rate_hz,
            "sensors.radar": self.radar.sample_rate_hz,
        }


@dataclass(frozen=True)
class Truth:
    """The true signals on the simulator's uniform output grid."""

    time_s: FloatArray
    state: FloatArray
    state_names: tuple[str, ...]
    input: FloatArray
    input_names: tuple[str, ...]
    creep_force_n: FloatArray
    normal_force_n: FloatArray
    contact_names: tuple[str, ...]
    grade_pull_mps2: FloatArray
    """``g sin(theta)`` where the body is: what a body accelerometer feels of the grade."""


def measure(
    truth: Truth,
    channels: Sequence[Sensor],
    sensors: Sensors,
    rng: np.random.Generator,
    sensor_truth: dict[str, FloatArray] | None = None,
) -> dict[str, Measurement]:
    """Every sensor channel (:func:`railobs.plants.channels.sensors_of`) a scenario's vehicle
    carries over the run, by channel name, their noise drawn in that order. What a sensor's
    own error truly was (the accelerometer's bias, ``accelerometer_bias_mps2``) goes into
    ``sensor_truth``, on the truth's grid."""
    measured: dict[str, Measurement] = {}
    contacts = len(truth.contact_names)
    for sensor in channels:
        i = sensor.index
        if sensor.kind in ("wheel-encoder", "reference-encoder"):
            encoder = sensors.encoder(sensor.kind)
            measured[sensor.channel] = _encoder(truth.time_s, truth.state[:, i], encoder, rng)
        elif sensor.kind == "torque":
            t = sensors.torque
            measured[sensor.channel] = _sampled(
                truth.time_s, truth.input[:, i], t.sample_rate_hz, t.noise_nm, t.resolution_nm, rng
            )
        elif sensor.kind == "pressure":
            p = sensors.pressure
            measured[sensor.channel] = _sampled(
                truth.time_s,
                truth.input[:, i],
                p.sample_rate_hz,
                p.noise_bar,
                p.resolution_bar,
                rng,
            )
        elif sensor.kind == "accelerometer":
            if sensors.accelerometer.present:
                reading, bias = _accelerometer(
                    truth.time_s,
                    truth.state[:, i],
                    truth.grade_pull_mps2,
                    sensors.accelerometer,
                    rng,
                )
                measured[sensor.channel] = reading
                if sensor_truth is not None:
                    sensor_truth[BIAS_NAME] = np.interp(truth.time_s, reading.time_s, bias)
        elif sensor.kind == "radar":
            if sensors.radar.present:
                measured[sensor.channel] = _radar(
                    truth.time_s, truth.state[:, i], sensors.radar, rng
                )
        else:
            f = sensors.force
            force = (
                truth.creep_force_n[:, i] if i < contacts else truth.normal_force_n[:, i - contacts]
            )
            measured[sensor.channel] = _sampled(
                truth.time_s, force, f.sample_rate_hz, f.noise_n, f.resolution_n, rng
            )
    return measured


def _sample_times(time_s: FloatArray, rate_hz: float) -> FloatArray:
    count = int(np.floor((time_s[-1] - time_s[0]) * rate_hz + 1e-9)) + 1
    return np.asarray(time_s[0] + np.arange(count) / rate_hz, dtype=float)


def _noisy_quantised(
    values: FloatArray, noise: float, resolution: float, rng: np.random.Generator
) -> FloatArray:
    noisy = values + rng.normal(0.0, noise, values.shape) if noise > 0 else values
    return np.asarray(np.round(noisy / resolution) * resolution, dtype=float)


def _sampled(
    time_s: FloatArray,
    values: FloatArray,
    rate_hz: float,
    noise: float,
    resolution: float,
    rng: np.random.Generator,
) -> Measurement:
    times = _sample_times(time_s, rate_hz)
    exact = np.interp(times, time_s, values)
    return Measurement(times, _noisy_quantised(exact, noise, resolution, rng))


def _encoder(
    time_s: FloatArray, omega_radps: FloatArray, encoder: EncoderSettings, rng: np.random.Generator
) -> Measurement:
    """Pulse counting over a sliding window; before t = 0 the wheel turned at its initial speed."""
    angle = np.concatenate(
        ([0.0], np.cumsum(0.5 * (omega_radps[1:] + omega_radps[:-1]) * np.diff(time_s)))
    )
    angle += rng.uniform(0.0, 2.0 * np.pi)  # where the first pulse edge lies is arbitrary

    def angle_at(t: FloatArray) -> FloatArray:
        inside = np.interp(t, time_s, angle)
        before = angle[0] + omega_radps[0] * (t - time_s[0])
        return np.where(t < time_s[0], before, inside)

    times = _sample_times(time_s, encoder.sample_rate_hz)
    pulses_per_rad = encoder.pulses_per_rev / (2.0 * np.pi)
    counts_now = np.floor(angle_at(times) * pulses_per_rad)
    counts_then = np.floor(angle_at(times - encoder.window_s) * pulses_per_rad)
    speed = (counts_now - counts_then) / (pulses_per_rad * encoder.window_s)
    return Measurement(
        times, _noisy_quantised(speed, encoder.noise_radps, encoder.resolution_radps, rng)
    )


def _accelerometer(
    time_s: FloatArray,
    speed_mps: FloatArray,
    grade_pull_mps2: FloatArray,
    accelerometer: AccelerometerSettings,
    rng: np.random.Generator,
) -> tuple[Measurement, FloatArray]:
    """``dv/dt + g sin(theta) + b + n`` at its sample rate, and ``b``, a random walk from
    ``bias_mps2``."""
    times = _sample_times(time_s, accelerometer.sample_rate_hz)
    specific_force = np.gradient(speed_mps, time_s) + grade_pull_mps2
    acceleration = np.interp(times, time_s, specific_force)
    step_std = accelerometer.bias_drift_mps2 / np.sqrt(accelerometer.sample_rate_hz)
    bias = accelerometer.bias_mps2 + np.cumsum(rng.normal(0.0, step_std, times.size))
    reading = _noisy_quantised(
        acceleration + bias, accelerometer.noise_mps2, accelerometer.resolution_mps2, rng
    )
    return Measurement(times, reading), bias


def _radar(
    time_s: FloatArray, speed_mps: FloatArray, radar: RadarSettings, rng: np.random.Generator
) -> Measurement:
    """The ground speed with noise in proportion to it, missing over its dropouts."""
    times = _sample_times(time_s, radar.sample_rate_hz)
    speed = np.interp(times, time_s, speed_mps)
    duration = float(times[-1] - times[0]) if times.size else 0.0
    starts = np.sort(rng.uniform(0.0, duration, rng.poisson(radar.dropouts_per_s * duration)))
    noise = rng.normal(0.0, 1.0, times.size) * (
        radar.noise_share * np.abs(speed) + radar.noise_floor_mps
    )
    seen = np.ones(times.size, dtype=bool)
    for start in starts:
        seen &= ~((times >= start) & (times < start + radar.dropout_s))
    values = np.round((speed + noise) / radar.resolution_mps) * radar.resolution_mps
    return Measurement(times[seen], values[seen])
