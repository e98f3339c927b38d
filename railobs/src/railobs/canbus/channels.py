"""Which DBC signal carries which plant channel, for each plant.

The DBC's signals are slots (``Wheel1Speed`` .. ``Wheel4Speed``); a channel
map says what each slot is on a given rig: the running gear's wheels
``lr, ll, tr, tl`` are slots 1-4, the braked wheelset and the locomotive use
slot 1. Inputs map a received signal to a measurement channel (the run
file's and the observers' names); outputs map an estimate to the signal that
publishes it. A channel the plant lacks is simply not in its map: its frame
is not sent, or its slot goes out flagged invalid.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

Signal = tuple[str, str]
"""``(frame name, signal name)`` in the DBC."""

_WHEEL_SPEED_FRAME = {
    1: "RigWheelSpeed12",
    2: "RigWheelSpeed12",
    3: "RigWheelSpeed34",
    4: "RigWheelSpeed34",
}
_MOTOR_FRAME = {
    1: "RigMotorTorque12",
    2: "RigMotorTorque12",
    3: "RigMotorTorque34",
    4: "RigMotorTorque34",
}
_EST_SPEED_FRAME = {1: "GwSpeed12", 2: "GwSpeed12", 3: "GwSpeed34", 4: "GwSpeed34"}
_TORQUE_COMMAND_FRAME = {
    1: "CtrlTorqueCommand12",
    2: "CtrlTorqueCommand12",
    3: "CtrlTorqueCommand34",
    4: "CtrlTorqueCommand34",
}
_EST_FORCE_FRAME = {
    1: "GwCreepForce12",
    2: "GwCreepForce12",
    3: "GwCreepForce34",
    4: "GwCreepForce34",
}


STD_FRAME: Mapping[str, str] = {
    "GwSpeed12": "GwSpeedStd",
    "GwSpeed34": "GwSpeedStd",
    "GwVehicleSpeed": "GwSpeedStd",
    "GwFriction": "GwFrictionStd",
    "GwCreepForce12": "GwCreepForceStd",
    "GwCreepForce34": "GwCreepForceStd",
}
"""The frame that carries the standard deviations of each estimate frame's values."""
STD_SUFFIX = "Std"


@dataclass(frozen=True)
class ChannelMap:
    plant: str
    inputs: Mapping[Signal, str]
    """Received signal to measurement channel."""
    outputs: Mapping[str, Signal]
    """Estimate name to the signal that publishes it."""
    commands: Mapping[str, Signal]
    """Plant input to the command signal that sets it on a closed-loop rig."""

    @property
    def input_frames(self) -> tuple[str, ...]:
        """The frames that carry at least one of the plant's channels, in DBC id order."""
        return tuple(dict.fromkeys(frame for frame, _ in sorted(self.inputs, key=_frame_order)))

    @property
    def std_outputs(self) -> dict[str, Signal]:
        """Estimate name to the signal that publishes its standard deviation (the value's
        signal name with ``Std``, in the :data:`STD_FRAME` of the value's frame)."""
        return {
            name: (STD_FRAME[frame], f"{signal}{STD_SUFFIX}")
            for name, (frame, signal) in self.outputs.items()
        }

    def signal_of(self, channel: str) -> Signal | None:
        """The signal that carries measurement ``channel``, if the plant has it on the bus."""
        for signal, name in self.inputs.items():
            if name == channel:
                return signal
        return None


def _frame_order(signal: Signal) -> tuple[int, str]:
    order = (
        "RigWheelSpeed12",
        "RigWheelSpeed34",
        "RigRoller",
        "RigMotorTorque12",
        "RigMotorTorque34",
        "RigBrake",
    )
    frame = signal[0]
    return (order.index(frame), frame) if frame in order else (len(order), frame)


def _wheel_inputs(
    slot: int, speed: str, torque: str | None, force_contact: str | None
) -> dict[Signal, str]:
    mapped: dict[Signal, str] = {(_WHEEL_SPEED_FRAME[slot], f"Wheel{slot}Speed"): speed}
    if torque is not None:
        mapped[(_MOTOR_FRAME[slot], f"Motor{slot}Torque")] = torque
    if force_contact is not None:
        mapped[(f"RigForceWheel{slot}", f"Wheel{slot}Fx")] = f"creep_force_{force_contact}_n"
        mapped[(f"RigForceWheel{slot}", f"Wheel{slot}Fz")] = f"normal_force_{force_contact}_n"
    return mapped


def _torque_command(slot: int) -> Signal:
    return (_TORQUE_COMMAND_FRAME[slot], f"Motor{slot}TorqueCommand")


def _wheel_outputs(slot: int, speed: str, contact: str, mu: bool) -> dict[str, Signal]:
    mapped = {
        speed: (_EST_SPEED_FRAME[slot], f"EstWheel{slot}Speed"),
        f"creep_force_{contact}_n": (_EST_FORCE_FRAME[slot], f"EstWheel{slot}CreepForce"),
    }
    if mu:
        mapped[f"mu_{contact}"] = ("GwFriction", f"EstWheel{slot}Mu")
    return mapped


def _running_gear() -> ChannelMap:
    inputs: dict[Signal, str] = {("RigRoller", "RollerSpeed"): "omega_roller_radps"}
    outputs: dict[str, Signal] = {
        "omega_roller_radps": ("GwVehicleSpeed", "EstRollerSpeed"),
        "reference_speed_mps": ("GwVehicleSpeed", "EstVehicleSpeed"),
    }
    for slot, wheel in enumerate(("lr", "ll", "tr", "tl"), start=1):
        inputs |= _wheel_inputs(slot, f"omega_{wheel}_radps", f"motor_torque_{wheel}_nm", wheel)
        outputs |= _wheel_outputs(slot, f"omega_{wheel}_radps", wheel, mu=True)
    commands = {
        f"motor_torque_{wheel}_nm": _torque_command(slot)
        for slot, wheel in enumerate(("lr", "ll", "tr", "tl"), start=1)
    }
    return ChannelMap("running-gear", inputs, outputs, commands)


def _braked_wheelset() -> ChannelMap:
    inputs = _wheel_inputs(1, "omega_wheelset_radps", None, "wheelset") | {
        ("RigRoller", "RollerSpeed"): "omega_roller_radps",
        ("RigRoller", "RollerTorque"): "roller_torque_nm",
        ("RigBrake", "BrakePressure"): "brake_pressure_bar",
    }
    outputs = _wheel_outputs(1, "omega_wheelset_radps", "wheelset", mu=True) | {
        "omega_roller_radps": ("GwVehicleSpeed", "EstRollerSpeed"),
        "reference_speed_mps": ("GwVehicleSpeed", "EstVehicleSpeed"),
    }
    commands = {
        "roller_torque_nm": ("CtrlBrakeCommand", "RollerTorqueCommand"),
        "brake_pressure_bar": ("CtrlBrakeCommand", "BrakePressureCommand"),
    }
    return ChannelMap("braked-wheelset", inputs, outputs, commands)


def _locomotive() -> ChannelMap:
    inputs = _wheel_inputs(1, "omega_wheel_radps", "motor_torque_nm", None)
    outputs = _wheel_outputs(1, "omega_wheel_radps", "axle", mu=False) | {
        "reference_speed_mps": ("GwVehicleSpeed", "EstVehicleSpeed"),
    }
    return ChannelMap("locomotive", inputs, outputs, {"motor_torque_nm": _torque_command(1)})


CHANNEL_MAPS: Mapping[str, ChannelMap] = {
    m.plant: m for m in (_running_gear(), _braked_wheelset(), _locomotive())
}
