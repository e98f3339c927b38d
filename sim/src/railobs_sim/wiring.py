"""How a scenario's demands, controllers and sensors attach to each plant's inputs and states."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass


@dataclass(frozen=True)
class SensorLayout:
    """Which of a plant's states and inputs its sensors measure."""

    wheel_states: tuple[int, ...]
    reference_states: tuple[int, ...]
    torque_inputs: tuple[int, ...]
    pressure_inputs: tuple[int, ...]
    force_torque_sensors: bool
    """Force-torque sensors in the wheel modules (rigs only): ``Fx``, ``Fz`` per contact."""


@dataclass(frozen=True)
class Wiring:
    demand_channels: tuple[str, ...]
    """The scenario's ``[command]`` keys this plant takes."""
    input_demand: tuple[int, ...]
    """For each plant input, the demand channel that drives it."""
    controlled_inputs: tuple[int, ...]
    """Inputs the slip/slide control and the speed limiter act on, one per contact."""
    torque_controlled: bool
    """Whether the controlled inputs are torques (the speed limiter applies) or brake pressure."""
    sensors: SensorLayout


WIRING: Mapping[str, Wiring] = {
    "running-gear": Wiring(
        demand_channels=("motor_torque_nm",),
        input_demand=(0, 0, 0, 0),
        controlled_inputs=(0, 1, 2, 3),
        torque_controlled=True,
        sensors=SensorLayout((0, 1, 2, 3), (4,), (0, 1, 2, 3), (), True),
    ),
    "braked-wheelset": Wiring(
        demand_channels=("roller_torque_nm", "brake_pressure_bar"),
        input_demand=(0, 1),
        controlled_inputs=(1,),
        torque_controlled=False,
        sensors=SensorLayout((0,), (1,), (0,), (1,), True),
    ),
    "locomotive": Wiring(
        demand_channels=("motor_torque_nm",),
        input_demand=(0,),
        controlled_inputs=(0,),
        torque_controlled=True,
        # A locomotive measures only its motors' speed and torque: no axle gives the true speed.
        sensors=SensorLayout((0,), (), (0,), (), False),
    ),
}
