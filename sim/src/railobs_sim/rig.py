"""The rig emulator: a scenario's plant in real time, its sensors on CAN at their DBC cycle times.

Simulated time runs at ``speed`` times the monotonic clock from the start.
Every sensor frame is due at whole multiples of its ``GenMsgCycleTime``
(``t_k = k T``, deadlines added to, never reset, so the mean period does not
drift). Before a deadline the plant is stepped up to its instant and the
channels of every frame due then are sampled (:mod:`railobs_sim.live_sensors`)
and encoded, so that at the deadline only the sends are left, back to back.
The wait sleeps to :data:`SPIN_S` before the deadline and spins the rest: a
sleep alone wakes up to half a millisecond late now and then. A value beyond
its signal's range is sent at the range's end, as a real sensor saturates,
and counted.

On a closed-loop rig the plant's inputs are the commands the controllers
send (``CtrlTorqueCommand12/34``, ``CtrlBrakeCommand``), checked and counted
by the same codec as everything else, instead of the scenario's demands.
Until the first command, and when none has come for
:data:`COMMAND_TIMEOUT_S`, every commanded input is zero.
"""

from __future__ import annotations

import heapq
import math
import threading
import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import can
import numpy as np
from can.interfaces.socketcan import SocketcanBus
from cantools.database.can import Database, Message

from railobs.canbus.channels import ChannelMap, Conversion
from railobs.canbus.codec import FrameDecoder, FrameEncoder, Reading, signal_range
from railobs.canbus.database import cycle_time_s
from railobs.canbus.ingest import ingest
from railobs.canbus.listening import frames_named, listen_only_to
from railobs.canbus.mapping import BusMapping, shipped_mapping
from railobs.canbus.multiplex import Page, pages_of
from railobs_sim.live_sensors import LiveSensors
from railobs_sim.scenario import Scenario
from railobs_sim.stepper import PlantStepper

COMMAND_TIMEOUT_S = 0.1
"""Plant seconds without a command after which the commanded inputs are zero."""
LATE_S = 0.001
SPIN_S = 0.0003
"""How long before a deadline the wait stops sleeping and spins on the clock."""
"""A frame sent more than this after its deadline counts as late."""


@dataclass
class RigReport:
    """What the emulator did, printed when it stops."""

    simulated_s: float = 0.0
    wall_s: float = 0.0
    sent: Counter[str] = field(default_factory=Counter)
    send_failures: int = 0
    saturated: Counter[str] = field(default_factory=Counter)
    unavailable: Counter[str] = field(default_factory=Counter)
    """Frames not sent because their sensor had no reading (a radar's dropout)."""
    late: int = 0
    max_lateness_s: float = 0.0
    commands_used: int = 0
    commands_rejected: Counter[str] = field(default_factory=Counter)
    ended_by: str = "end of scenario"

    def summary(self, scenario: str) -> str:
        lines = [
            f"rig: {scenario}: {self.simulated_s:.2f} s simulated in {self.wall_s:.2f} s "
            f"({self.ended_by})",
            f"rig: sent {sum(self.sent.values())} frames "
            + ", ".join(f"{name} {count}" for name, count in sorted(self.sent.items())),
            f"rig: late {self.late} (max {1000 * self.max_lateness_s:.2f} ms), "
            f"send failures {self.send_failures}, saturated {sum(self.saturated.values())}, "
            f"not sent for want of a reading {sum(self.unavailable.values())}",
        ]
        if self.commands_used or self.commands_rejected:
            rejected = ", ".join(f"{r} {n}" for r, n in sorted(self.commands_rejected.items()))
            lines.append(f"rig: commands used {self.commands_used}, rejected {rejected or 0}")
        return "\n".join(lines)


@dataclass(frozen=True)
class _Frame:
    name: str
    period_s: float
    signals: tuple[str, ...]
    channels: tuple[str | None, ...]
    """The channel each signal carries; None for a slot this plant does not have (sent as 0)."""
    ranges: tuple[tuple[float, float], ...]
    conversions: tuple[Conversion, ...]
    """Each signal's channel value to the signal's (the mapping's, inverted)."""
    extended: bool
    """A 29-bit id."""
    fd: bool
    """A CAN FD frame (sent with bit-rate switching)."""
    selector: Mapping[str, int]
    """The page of a multiplexed frame this is (its multiplexer's value); empty if plain."""
    phase_s: float
    """When its first instance is due: a multiplexed frame's pages go in turn, one a cycle."""


class RigEmulator:
    def __init__(
        self,
        scenario: Scenario,
        bus: can.BusABC,
        *,
        speed: float = 1.0,
        closed_loop: bool = False,
        listener: can.Listener | None = None,
        clock: Callable[[], float] = time.monotonic,
        mapping: BusMapping | None = None,
    ) -> None:
        """``mapping``: the frames the rig sends and obeys (the shipped rig's if None)."""
        if not speed > 0:
            raise ValueError(f"--speed must be above 0, not {speed}")
        self._scenario = scenario
        self._bus = bus
        self._speed = speed
        self._listener = listener
        self._clock = clock
        mapping = shipped_mapping() if mapping is None else mapping
        database = mapping.database
        self._encoder = FrameEncoder(database, mapping.plants[scenario.plant.name].protections)
        self._stepper = PlantStepper(scenario)
        seed = scenario.settings.scenario.seed
        self._sensors = LiveSensors(scenario, self._stepper, np.random.default_rng(seed))
        channel_map = mapping.plants[scenario.plant.name]
        self._cycles_s: dict[str, float] = {}
        self._frames = self._input_frames(database, channel_map)
        self._commands: FrameDecoder | None = None
        if closed_loop:
            self._commands = FrameDecoder(database, channel_map.commands_as_inputs())
        inputs = scenario.plant.input_names
        self._command_index = {name: inputs.index(name) for name in channel_map.commands}
        self._command_frames = {frame for frame, _ in channel_map.commands.values()}
        if closed_loop:
            listen_only_to(
                bus,
                frames_named(database, self._command_frames),
                in_kernel=isinstance(bus, SocketcanBus),
            )
            # What the socket took in before the filters and before this rig ran: the
            # controller's commands to a plant not yet started, and the other nodes' frames,
            # which may have filled the socket and dropped commands (a gap in their counters).
            while bus.recv(timeout=0.0) is not None:
                pass
        self._command = np.zeros(len(inputs))
        self._command_wall_s = -math.inf
        self.report = RigReport()

    def _input_frames(self, database: Database, channel_map: ChannelMap) -> list[_Frame]:
        """Each input frame the rig has a sensor for, a page of a multiplexed frame each."""
        frames = []
        for name in channel_map.input_frames:
            message = self._encoder.message(name)
            pages = [self._page(message, page, channel_map) for page in pages_of(message)]
            if not any(channel for _, channels in pages for channel in channels):
                continue
            # An event frame (no cycle time; the mapping gives it a timeout): twice a timeout.
            cycle_s = cycle_time_s(database, name) or channel_map.timeouts_s[name] / (
                2 * len(pages)
            )
            self._cycles_s[name] = cycle_s
            for k, (page, channels) in enumerate(pages):
                signals = page.signals
                frames.append(
                    _Frame(
                        name=name,
                        period_s=cycle_s * len(pages),
                        signals=signals,
                        channels=channels,
                        ranges=tuple(signal_range(message.get_signal_by_name(s)) for s in signals),
                        conversions=tuple(channel_map.conversion((name, s)) for s in signals),
                        extended=bool(message.is_extended_frame),
                        fd=bool(message.is_fd),
                        selector=page.selector,
                        phase_s=k * cycle_s,
                    )
                )
        return frames

    def _page(
        self, message: Message, page: Page, channel_map: ChannelMap
    ) -> tuple[Page, tuple[str | None, ...]]:
        """``page`` without the signals the protection owns, and the channel each signal
        carries (None: a slot this rig has no sensor for, sent as 0)."""
        owned = channel_map.protection(message.name).signals
        signals = tuple(s for s in page.signals if s not in owned)
        channels = tuple(
            channel_map.inputs.get((message.name, s))
            if channel_map.inputs.get((message.name, s)) in self._sensors.channels
            else None
            for s in signals
        )
        return Page(page.selector, signals), channels

    @property
    def plant(self) -> PlantStepper:
        """The plant as the rig has advanced it (its state, its current inputs)."""
        return self._stepper

    @property
    def frame_periods_s(self) -> dict[str, float]:
        """Each frame's cycle: the time between two of its instances (pages)."""
        return dict(self._cycles_s)

    def run(self, stop: threading.Event) -> RigReport:
        """Run to the scenario's end, a standstill (if the scenario says) or ``stop``."""
        duration = self._scenario.settings.scenario.duration_s
        due = [(frame.phase_s, order, 0) for order, frame in enumerate(self._frames)]
        heapq.heapify(due)
        start_wall, start_epoch = self._clock(), time.time()
        report = self.report
        while due:
            t_s = due[0][0]
            if t_s > duration + 1e-9:
                break
            burst = []  # every frame due at this instant, sent back to back
            while due and due[0][0] == t_s:
                burst.append(heapq.heappop(due)[1:])
            self._drain_commands()  # a late rig waits for nothing: take what has come
            if not self._advance_to(t_s):
                report.ended_by = "standstill"
                break
            messages = [
                self._prepare(self._frames[order], t_s, start_epoch + t_s) for order, _ in burst
            ]
            deadline = start_wall + t_s / self._speed
            self._wait_until(deadline, stop)  # the plant and the frames are ready before it
            if stop.is_set():
                report.ended_by = "stopped by a signal"
                break
            lateness = self._clock() - deadline
            report.max_lateness_s = max(report.max_lateness_s, lateness)
            report.late += lateness > LATE_S
            for (order, k), message in zip(burst, messages, strict=True):
                frame = self._frames[order]
                if message is not None:
                    self._send(frame.name, message)
                else:
                    report.unavailable[frame.name] += 1
                heapq.heappush(due, (frame.phase_s + (k + 1) * frame.period_s, order, k + 1))
        self._drain_commands()
        report.simulated_s = self._stepper.t_s
        report.wall_s = self._clock() - start_wall
        return report

    def _drain_commands(self) -> None:
        """Take every command frame the kernel holds now (at the end: they arrived in time)."""
        if self._commands is None:
            return
        while (received := self._bus.recv(timeout=0.0)) is not None:
            self._take_command(received)

    def _advance_to(self, t_s: float) -> bool:
        stepper = self._stepper
        while stepper.t_s < t_s - 1e-12:
            if self._commands is not None:
                # in plant time: a rig run slower waits as much longer for its controller
                since_s = (self._clock() - self._command_wall_s) * self._speed
                stale = since_s > COMMAND_TIMEOUT_S
                stepper.command(np.zeros_like(self._command) if stale else self._command)
            stepper.step()
            self._sensors.record_step()
            if stepper.standstill():
                return False
        return True

    def _prepare(self, frame: _Frame, t_s: float, timestamp: float) -> can.Message | None:
        """The frame's message; None where a sensor has no reading now (a radar's dropout):
        such a sensor sends nothing."""
        sampled = self._sensors.sample(t_s, [c for c in frame.channels if c is not None])
        if any(math.isnan(value) for value in sampled.values()):
            return None
        payload: dict[str, float] = dict(frame.selector)
        for signal, channel, (low, high), conversion in zip(
            frame.signals, frame.channels, frame.ranges, frame.conversions, strict=True
        ):
            value = 0.0 if channel is None else conversion.to_signal(sampled[channel])
            if not low <= value <= high:
                self.report.saturated[signal] += 1
                value = min(max(value, low), high)
            payload[signal] = value
        frame_id, data = self._encoder.encode(frame.name, payload)
        return can.Message(
            arbitration_id=frame_id,
            data=data,
            is_extended_id=frame.extended,
            is_fd=frame.fd,
            bitrate_switch=frame.fd,
            is_rx=False,
            timestamp=timestamp,
        )

    def _send(self, name: str, message: can.Message) -> None:
        try:
            self._bus.send(message)
        except can.CanError:
            self.report.send_failures += 1
            return
        self.report.sent[name] += 1
        if self._listener is not None:
            self._listener.on_message_received(message)

    def _wait_until(self, deadline: float, stop: threading.Event) -> None:
        while not stop.is_set():
            remaining = deadline - self._clock()
            if remaining <= 0:
                return
            if remaining <= SPIN_S:
                time.sleep(0)  # spin, but let other threads have the interpreter
                continue
            if self._commands is None:
                time.sleep(min(remaining - SPIN_S, 0.05))
                continue
            received = self._bus.recv(timeout=min(remaining - SPIN_S, 0.05))
            if received is not None:
                self._take_command(received)

    def _take_command(self, message: can.Message) -> None:
        assert self._commands is not None
        now = self._clock()
        result = ingest(self._commands, message, now)
        if not isinstance(result, Reading):
            if result.frame in self._command_frames:  # other nodes' frames are not the rig's
                self.report.commands_rejected[result.reason.value] += 1
            return
        if not result.channels:
            return
        for channel, value in zip(result.channels, result.values, strict=True):
            self._command[self._command_index[channel]] = value
        self._command_wall_s = now
        self.report.commands_used += 1
        if self._listener is not None:
            self._listener.on_message_received(message)
