"""A traction and brake controller on the gateway's estimate frames: the scenario's demands
through its slide protection, acting only on what the gateway publishes, sent as ``Ctrl*``
command frames to a closed-loop rig.

It reads the estimates as a controller on the vehicle would: the vehicle speed and each
axle's speed with their valid flags (``GwVehicleSpeed``, ``GwSpeed12/34``), each frame's
counter and checksum checked by the same codec as everything else; it listens to the
estimate frames only on SocketCAN (the kernel filters the rest). While the vehicle speed
is not valid, or has not been heard for :data:`STALE_S`, the reference falls back to the
fastest axle whose own estimate is valid, its fall limited as the offline fastest-axle
reference's (:mod:`railobs_sim.speed_reference`); with none, each axle's command factor is
held. Commands go out at the slide control's period, by deadline.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import can
import numpy as np
from can.interfaces.socketcan import SocketcanBus

from railobs.arrays import FloatArray
from railobs.canbus.channels import VALID_CHANNEL_SUFFIX
from railobs.canbus.codec import FrameDecoder, FrameEncoder
from railobs.canbus.codec import Reading as FrameReading
from railobs.canbus.ingest import ingest
from railobs.canbus.listening import frames_named, listen_only_to
from railobs.canbus.mapping import BusMapping, shipped_mapping
from railobs_sim.controllers import LimitedAxleSpeed, Reading, Source, wheel_radius_m
from railobs_sim.demand import DemandSource
from railobs_sim.scenario import Scenario

STALE_S = 0.1
"""An estimate older than this (simulated seconds) is not acted on."""
SILENT_S = 2.0
"""Once heard, a gateway that sends no estimate frame for this long (simulated seconds) ends
the run. Estimates flagged not valid do not: the control falls back on them and goes on."""


@dataclass
class ControllerReport:
    """What the controller did, printed when it stops."""

    received: int = 0
    used: int = 0
    rejected: Counter[str] = field(default_factory=Counter)
    ignored: int = 0
    """Frames of other nodes (the rig's sensors), on a bus that does not filter them out in
    the kernel (:mod:`railobs.canbus.listening`)."""
    commands_sent: int = 0
    periods: int = 0
    on_estimates: int = 0
    on_fallback: int = 0
    held: int = 0
    ended_by: str = "end of scenario"

    def summary(self) -> str:
        rejected = ", ".join(f"{r} {n}" for r, n in sorted(self.rejected.items())) or "0"
        return (
            f"controller: received {self.received} frames, used {self.used}, rejected "
            f"{rejected}, of other nodes {self.ignored}; sent {self.commands_sent} commands "
            f"over {self.periods} periods: on the estimates {self.on_estimates}, on the "
            f"fastest axle {self.on_fallback}, held {self.held} ({self.ended_by})"
        )


class GatewayReference:
    """The latest estimates heard on the bus, as a slide control's reference."""

    def __init__(self, scenario: Scenario, clock: Callable[[], float]) -> None:
        plant = scenario.plant
        self._wheels = tuple(plant.state_names[i] for i in plant.channels.wheel_states)
        self._radius = wheel_radius_m(plant)
        self._fallback = LimitedAxleSpeed(
            scenario.settings.command.reference.deceleration_limit_mps2, braking=True
        )
        self._clock = clock
        self._latest: dict[str, tuple[float, float]] = {}
        """Channel to ``(value, wall time heard)``."""
        self.last = Reading(math.nan, np.full(len(self._wheels), math.nan), False, Source.ESTIMATES)
        """The last reading given (not valid: the command factors held)."""

    def take(self, reading: FrameReading, wall_s: float) -> None:
        for channel, value in zip(reading.channels, reading.values, strict=True):
            self._latest[channel] = (float(value), wall_s)

    def _valid(self, name: str, now: float) -> float:
        value, heard = self._latest.get(name, (math.nan, -math.inf))
        flag, _ = self._latest.get(name + VALID_CHANNEL_SUFFIX, (0.0, -math.inf))
        return value if flag >= 0.5 and now - heard <= STALE_S else math.nan

    def read(self, t_s: float, x: FloatArray | None) -> Reading:
        self.last = self._read(t_s, x)
        return self.last

    def _read(self, t_s: float, x: FloatArray | None) -> Reading:
        del x
        now = self._clock()
        wheels = self._radius * np.array([self._valid(w, now) for w in self._wheels])
        speed = self._valid("reference_speed_mps", now)
        if math.isfinite(speed) and np.isfinite(wheels).all():
            self._fallback.hold(t_s, speed)
            return Reading(speed, wheels, True, Source.ESTIMATES)
        if not np.isfinite(wheels).any():
            return Reading(math.nan, wheels, False, Source.ESTIMATES)
        fastest = self._fallback(t_s, wheels)
        return Reading(
            fastest, np.where(np.isfinite(wheels), wheels, fastest), True, Source.FASTEST_AXLE
        )

    def heard_since_s(self) -> float:
        """How long since any estimate frame was heard (0 before the first: still waiting)."""
        if not self._latest:
            return 0.0
        return self._clock() - max(heard for _, heard in self._latest.values())

    def record_step(self) -> None:
        return None


class BrakeController:
    """The scenario's demands through its slide control on :class:`GatewayReference`."""

    def __init__(
        self,
        scenario: Scenario,
        bus: can.BusABC,
        *,
        mapping: BusMapping | None = None,
        speed: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        """``speed``: simulated seconds per wall second, the rig's (a rig run slower keeps the
        demands' and the slide control's times its own)."""
        if not speed > 0:
            raise ValueError(f"--speed must be above 0, not {speed}")
        mapping = shipped_mapping() if mapping is None else mapping
        self._speed = speed
        channel_map = mapping.plants[scenario.plant.name]
        self._scenario = scenario
        self._bus = bus
        self._wall_clock = clock
        self._decoder = FrameDecoder(mapping.database, channel_map.outputs_as_inputs())
        self._estimate_frames = {frame for frame, _ in channel_map.outputs.values()}
        listen_only_to(
            bus,
            frames_named(mapping.database, self._estimate_frames),
            in_kernel=isinstance(bus, SocketcanBus),
        )
        self._encoder = FrameEncoder(mapping.database, channel_map.protections)
        self._commands: dict[str, dict[str, int]] = {}
        for k, name in enumerate(scenario.plant.input_names):
            if name in channel_map.commands:
                frame, signal = channel_map.commands[name]
                self._commands.setdefault(frame, {})[signal] = k
        self._conversions = {
            signal: channel_map.conversion(signal) for signal in channel_map.commands.values()
        }
        self.reference = GatewayReference(scenario, self._clock)
        self._source = DemandSource(scenario)
        self._source.reference = self.reference
        self.report = ControllerReport()

    def _clock(self) -> float:
        """Simulated time: the wall clock at the rig's speed."""
        return self._speed * self._wall_clock()

    def run(self, should_stop: Callable[[], bool] = lambda: False) -> ControllerReport:
        """Until the scenario's end, ``should_stop`` (a signal), or no estimate frame heard
        for :data:`SILENT_S` (the gateway has gone)."""
        settings = self._scenario.settings
        period = self._source.period_s
        start = self._clock()
        deadline = start + period
        while not should_stop():
            now = self._clock()
            if now < deadline:
                self._receive(deadline - now)
                continue
            t_s = deadline - start
            if t_s > settings.scenario.duration_s:
                break
            self._command(t_s)
            deadline += period
            if self.reference.heard_since_s() > SILENT_S:
                self.report.ended_by = "the gateway fell silent"
                break
        else:
            self.report.ended_by = "signal"
        return self.report

    def _receive(self, timeout_s: float) -> None:
        message = self._bus.recv(timeout=min(timeout_s / self._speed, 0.05))
        if message is None:
            return
        self.report.received += 1
        now = self._clock()
        result = ingest(self._decoder, message, now)
        if isinstance(result, FrameReading):
            if result.channels:
                self.reference.take(result, now)
                self.report.used += 1
            else:
                self.report.ignored += 1
        elif result.frame in self._estimate_frames:
            self.report.rejected[result.reason.value] += 1
        else:
            self.report.ignored += 1

    def _command(self, t_s: float) -> None:
        u = self._source(t_s, np.full(len(self._scenario.plant.state_names), math.nan))
        self.report.periods += 1
        reading = self.reference.last
        if not reading.valid:
            self.report.held += 1
        elif reading.source is Source.ESTIMATES:
            self.report.on_estimates += 1
        else:
            self.report.on_fallback += 1
        for frame, signals in self._commands.items():
            values = {
                signal: self._conversions[(frame, signal)].to_signal(float(u[k]))
                for signal, k in signals.items()
            }
            frame_id, data = self._encoder.encode(frame, values)
            self._bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
            self.report.commands_sent += 1
