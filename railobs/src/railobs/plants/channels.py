"""A plant's channels, declared once by the plant: what its sensors measure, what a scenario
commands and what the slip control acts on.

In the manner of python-control's named input/output systems, each plant names
its states and inputs (the unit in each name's suffix) and declares here which
of them are channels: the states its speed encoders measure (the wheels, then
the reference: a roller; a locomotive has none), the inputs measured on the bus
(motor torques, brake pressures), whether its wheel modules carry force-torque
sensors (``creep_force_<contact>_n``, ``normal_force_<contact>_n``), whether its body may
carry an accelerometer and a Doppler radar, the
demand channels a scenario's ``[command]`` sets and which input each drives.
The simulator's sensors, offline and live, the scenario's command keys, the
slip control and a mapping's check of its channels all read it: adding a
plant or a channel is one place.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol

SensorKind = Literal[
    "wheel-encoder", "reference-encoder", "torque", "pressure", "force", "accelerometer", "radar"
]
ACCELEROMETER_CHANNEL = "vehicle_acceleration_mps2"
"""A body accelerometer's reading: the specific force along the track, ``dv/dt + g sin``
of the grade, plus its bias."""
RADAR_CHANNEL = "radar_speed_mps"
"""A Doppler radar's ground speed."""
DEMANDS = ("motor_torque_nm", "roller_torque_nm", "brake_pressure_bar")
"""Every demand channel a scenario's ``[command]`` can set."""


@dataclass(frozen=True)
class Sensor:
    """One sensor channel."""

    channel: str
    kind: SensorKind
    index: int
    """The state (encoders) or input (torque, pressure) it measures; a force sensor's: its
    place among the plant's creep forces, then its normal forces."""


@dataclass(frozen=True)
class PlantChannels:
    wheel_states: tuple[int, ...]
    reference_states: tuple[int, ...]
    torque_inputs: tuple[int, ...]
    pressure_inputs: tuple[int, ...]
    force_torque_sensors: bool
    """Force-torque sensors in the wheel modules (rigs only): ``Fx``, ``Fz`` per contact."""
    demand_channels: tuple[str, ...]
    """The scenario's ``[command]`` keys this plant takes (of :data:`DEMANDS`)."""
    input_demand: tuple[int, ...]
    """For each plant input, the demand channel that drives it."""
    controlled_inputs: tuple[int, ...]
    """Inputs the slip/slide control and the speed limiter act on, one per contact."""
    torque_controlled: bool
    """Whether the controlled inputs are torques (the speed limiter applies) or brake pressure."""
    body_speed_state: int | None = None
    """The vehicle-speed state a body's accelerometer and Doppler radar measure, where the
    vehicle may carry them (a scenario says whether it does)."""


class NamedPlant(Protocol):
    @property
    def state_names(self) -> tuple[str, ...]: ...
    @property
    def input_names(self) -> tuple[str, ...]: ...
    @property
    def contact_names(self) -> tuple[str, ...]: ...
    @property
    def channels(self) -> PlantChannels: ...


def sensors_of(plant: NamedPlant) -> tuple[Sensor, ...]:
    """Every sensor channel of ``plant``: its encoders (wheels, then the reference), torques,
    pressures, then each contact's creep and normal force; the order the simulator draws their
    noise in."""
    channels = plant.channels
    sensors = [
        *(Sensor(plant.state_names[i], "wheel-encoder", i) for i in channels.wheel_states),
        *(Sensor(plant.state_names[i], "reference-encoder", i) for i in channels.reference_states),
        *(Sensor(plant.input_names[i], "torque", i) for i in channels.torque_inputs),
        *(Sensor(plant.input_names[i], "pressure", i) for i in channels.pressure_inputs),
    ]
    if channels.force_torque_sensors:
        contacts = len(plant.contact_names)
        for c, contact in enumerate(plant.contact_names):
            sensors.append(Sensor(f"creep_force_{contact}_n", "force", c))
            sensors.append(Sensor(f"normal_force_{contact}_n", "force", contacts + c))
    if channels.body_speed_state is not None:
        sensors.append(Sensor(ACCELEROMETER_CHANNEL, "accelerometer", channels.body_speed_state))
        sensors.append(Sensor(RADAR_CHANNEL, "radar", channels.body_speed_state))
    return tuple(sensors)
