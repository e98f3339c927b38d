"""Which DBC signal carries which plant channel: a channel map, as a mapping file gives it.

A channel map is one plant's part of a mapping file (:mod:`railobs.canbus.mapping`):
inputs map a received signal to a measurement channel (the run file's and the
observers' names), outputs map an estimate to the signal that publishes it,
commands a plant input to the signal that sets it on a closed-loop rig. Each
signal may carry its channel through a :class:`Conversion`. A channel the plant
lacks is simply not in its map: its frame is not sent, or its slot goes out
flagged invalid.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from railobs.canbus.database import VALID_SUFFIX
from railobs.canbus.protection import RAILOBS, Protection

Signal = tuple[str, str]
"""``(frame name, signal name)`` in the DBC."""
STD_SUFFIX = "Std"
"""An estimate's standard deviation goes in its value signal's name with this suffix."""
VALID_CHANNEL_SUFFIX = "_valid"
"""An estimate's valid flag (its value signal's ``Valid`` sibling), decoded, is its name with
this suffix."""


@dataclass(frozen=True)
class Conversion:
    """``channel = factor * signal + offset`` (the unit's factor times the mapping's scale)."""

    factor: float = 1.0
    offset: float = 0.0

    def to_channel(self, value: float) -> float:
        return self.factor * value + self.offset

    def to_signal(self, value: float) -> float:
        return (value - self.offset) / self.factor


IDENTITY = Conversion()


@dataclass(frozen=True)
class ChannelMap:
    plant: str
    inputs: Mapping[Signal, str]
    """Received signal to measurement channel."""
    outputs: Mapping[str, Signal]
    """Estimate name to the signal that publishes it."""
    commands: Mapping[str, Signal]
    """Plant input to the command signal that sets it on a closed-loop rig."""
    conversions: Mapping[Signal, Conversion] = field(default_factory=dict)
    """Where a signal is not its channel in the channel's unit (absent: the identity)."""
    std_frames: Mapping[str, str] = field(default_factory=dict)
    """Value frame to the frame that carries its estimates' standard deviations."""
    frame_order: tuple[str, ...] = ()
    """The DBC's frames in id order: the order input frames are listed (and sent) in."""
    protections: Mapping[str, Protection] = field(default_factory=dict)
    """Frame name to its end-to-end protection (absent: railobs' own)."""
    timeouts_s: Mapping[str, float] = field(default_factory=dict)
    """Input frame to how long each of its channels may go unrefreshed (s): the mapping's
    ``timeout_ms``, else the DBC's cycle time times the frame's pages (0: an event frame)."""
    channel_timeouts_s: Mapping[str, float] = field(default_factory=dict)
    """Input channel to a timeout of its own (an entry's ``timeout_ms``), where its signal is
    refreshed apart from the rest of its frame; absent: its frame's."""
    missing_codes: Mapping[Signal, tuple[int, ...]] = field(default_factory=dict)
    """Input signal to its raw "not available" and "error" codes: a frame carrying one is
    used, but not for that signal's channel."""

    def conversion(self, signal: Signal) -> Conversion:
        return self.conversions.get(signal, IDENTITY)

    def protection(self, frame: str) -> Protection:
        return self.protections.get(frame, RAILOBS)

    @property
    def input_frames(self) -> tuple[str, ...]:
        """The frames that carry at least one of the plant's channels, in DBC id order."""
        frames = dict.fromkeys(frame for frame, _ in self.inputs)
        order = {name: k for k, name in enumerate(self.frame_order)}
        return tuple(sorted(frames, key=lambda f: (order.get(f, len(order)), f)))

    @property
    def std_outputs(self) -> dict[str, Signal]:
        """Estimate name to the signal that publishes its standard deviation (the value's
        signal name with ``Std``, in the std frame of the value's frame), where it has one."""
        return {
            name: (self.std_frames[frame], f"{signal}{STD_SUFFIX}")
            for name, (frame, signal) in self.outputs.items()
            if frame in self.std_frames
        }

    def signal_of(self, channel: str) -> Signal | None:
        """The signal that carries measurement ``channel``, if the plant has it on the bus."""
        for signal, name in self.inputs.items():
            if name == channel:
                return signal
        return None

    def outputs_as_inputs(self) -> ChannelMap:
        """This map with the estimate signals, and each one's ``Valid`` sibling (as
        ``<estimate>_valid``), as its inputs: what a controller on the gateway's frames
        decodes."""
        inputs: dict[Signal, str] = {}
        for name, (frame, signal) in self.outputs.items():
            inputs[(frame, signal)] = name
            inputs[(frame, f"{signal}{VALID_SUFFIX}")] = f"{name}{VALID_CHANNEL_SUFFIX}"
        return ChannelMap(
            self.plant, inputs, {}, {}, self.conversions, self.std_frames, self.frame_order,
            self.protections,
        )  # fmt: skip

    def commands_as_inputs(self) -> ChannelMap:
        """This map with the command signals as its inputs: what the rig decodes."""
        return ChannelMap(
            self.plant,
            {signal: name for name, signal in self.commands.items()},
            {},
            {},
            self.conversions,
            self.std_frames,
            self.frame_order,
            self.protections,
        )
