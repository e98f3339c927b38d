"""The gateway's tick, with no thread and no I/O: :meth:`GatewayCore.step` turns the
latest-value store's snapshot at ``now`` into a :class:`TickOutput` (the estimates, the CAN
frames due, the Zenoh payloads due). The drivers (:mod:`.live`, :mod:`.replay`) feed the
store and hand each output on.

A tick:

1. applies the commands obeyed since the last tick (select an observer, restart);
2. takes the snapshot; an input a second sender follows is not used, and nothing is valid
   while it does nor for ``RECONVERGE_S`` after (:mod:`.input_health`); a speed that moved
   faster than the plant can is not used either (:mod:`.plausibility`);
3. steps every observer at plant time :math:`t = s\\,(now - t_0)` (``s``: the time scale);
4. encodes the primary observer's estimate frames due, ``GwStatus`` when due or when its
   stale mask or alarms change, ``GwInputHealth`` likewise, ``GwCounters`` when due;
5. takes the Zenoh payloads due (:mod:`.payload`): the status whole, each observer's estimates
   as lists, made into their payload by the Zenoh publisher's thread.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Protocol

import msgspec
import numpy as np

from railobs.canbus.codec import Reading
from railobs.observers import Estimate
from railobs.units import unit_symbol
from railobs_gateway.counters import Counters
from railobs_gateway.keys import estimate_key, status_key
from railobs_gateway.parts import Parts
from railobs_gateway.payload import (
    SCHEMA_VERSION,
    EstimateSample,
    InfoPayload,
    LoopStatus,
    Payload,
    StatusPayload,
)
from railobs_gateway.status_codec import FOREIGN_SENDER_ALARM, KERNEL_DROPS_ALARM

Frame = tuple[int, bytes]


class LoopTiming(Protocol):
    """What the loop's clock tells of its timing (:class:`~.ratekeeper.RateKeeper`)."""

    overruns: int
    last_lateness_s: float

    def take_max_lateness(self) -> float: ...


class Snapshots(Protocol):
    """The latest value of every channel and its age, at a tick (:class:`~.store.LatestValues`)."""

    def snapshot(self, now_s: float) -> tuple[np.ndarray, np.ndarray]: ...


class NoTiming:
    """The timing of a loop that keeps no deadlines (replay): never late."""

    overruns = 0
    last_lateness_s = 0.0

    def take_max_lateness(self) -> float:
        return 0.0


@dataclass(frozen=True)
class TickOutput:
    tick: int
    now_s: float
    """The tick's scheduled time on the gateway's clock."""
    t_s: float
    """Plant time."""
    estimates: dict[str, Estimate]
    """Every observer's, in the config's order."""
    frames: list[Frame]
    """CAN frames to send, ``(id, data)``."""
    payloads: list[tuple[str, Payload | EstimateSample]]
    """Zenoh samples to put, ``(key, payload)``, an estimate's still to be made a payload
    (:meth:`~.payload.EstimateSample.payload`): empty unless the core publishes on Zenoh."""


class GatewayCore:
    def __init__(
        self,
        parts: Parts,
        *,
        zenoh: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        """``zenoh``: build the Zenoh payloads (:attr:`zenoh`); ``clock``: the gateway's
        (commands, status)."""
        self.parts = parts
        self.counters = Counters()
        self.timing: LoopTiming = NoTiming()
        """The loop's clock; the live driver sets it."""
        self.started_s = 0.0
        """The loop's start on the gateway's clock; plant time runs from it."""
        self.zenoh = zenoh
        """Whether :meth:`step` builds the Zenoh payloads due; a driver with no session
        clears it."""
        self.store: Snapshots = parts.store
        """Where each tick's snapshot comes from: the parts' store, or the receiver
        process's (:mod:`.receiver_process`), which the live driver sets."""
        self._clock = clock
        self._scale = parts.config.loop.time_scale
        self._estimate_encoder = parts.estimate_encoder()
        self._pending_reset = False
        self._pending_select: int | None = None
        self._latest: dict[str, Estimate] = {}
        self._sequence = 0
        self._status_sequence = 0
        self._units: dict[str, dict[str, str]] = {}

    @property
    def primary(self) -> str:
        return self.parts.bank.primary.name

    def estimate_names(self, observer: str) -> tuple[str, ...]:
        return self.parts.bank.estimate_names(observer)

    def step(self, tick: int, now: float) -> TickOutput:
        """One tick at ``now`` (the gateway's clock); ``tick`` counts the loop's periods."""
        self.counters.ticks += 1
        self._apply_commands()
        t_s = (now - self.started_s) * self._scale
        estimates, frame_ages_s, conflicts = self._estimate(now, t_s)
        frames = self._frames(tick, now, frame_ages_s, conflicts)
        payloads = self._payloads(tick, t_s) if self.zenoh else []
        return TickOutput(tick, now, t_s, estimates, frames, payloads)

    def _estimate(
        self, now: float, t_s: float
    ) -> tuple[dict[str, Estimate], list[float], list[str]]:
        parts, health = self.parts, self.parts.health
        values, ages = self.store.snapshot(now)
        index = parts.frames
        # A frame is as old as its oldest channel (a multiplexed frame's pages come in turn),
        # one with a timeout of its own counted against that.
        frame_ages_s = np.maximum.reduceat(
            ages[index.age_channels] + index.age_offsets_s, index.age_starts
        ).tolist()
        # A second sender follows an input's counter: its values are not used, and nothing is
        # valid while it does (which estimates a forged channel would bend is the observer's
        # model, not the bus's; a forged wheel speed taken once bent ekf-pe's by 60 sigma).
        conflicts = health.conflicting_inputs(now)
        for frame in conflicts:
            ages[index.channels_of_frame[frame]] = math.inf
        if conflicts:
            health.distrust(now)
        ages = ages * self._scale
        for channel in parts.speed_plausibility(values, ages, t_s):
            ages[channel] = math.inf
            health.implausible(index.frame_of_channel[channel], now)
        self.counters.implausible_samples = parts.speed_plausibility.refused
        trusted = health.trusted(now)
        for name, estimate in parts.bank.step(t_s, values, ages).items():
            if not trusted:
                estimate.valid = np.zeros_like(estimate.valid)
            self._latest[name] = estimate
        return dict(self._latest), frame_ages_s, conflicts

    def _frames(
        self, tick: int, now: float, frame_ages_s: list[float], conflicts: list[str]
    ) -> list[Frame]:
        parts, health, schedule = self.parts, self.parts.health, self.parts.schedule
        primary = self._latest[self.primary]
        due = schedule.due(tick, self._estimate_encoder.frame_names)
        frames = (
            self._estimate_encoder.encode(primary.values, primary.valid, primary.std, due)
            if due
            else []
        )
        stale_changed = health.update_stale(now, frame_ages_s)
        alarms_changed = health.update_alarms(now, bool(conflicts), self.counters.kernel_dropped)
        if schedule.frame_due(tick, "GwStatus") or stale_changed or alarms_changed:
            jitter_us = self.timing.take_max_lateness() * 1e6
            status = parts.status_codec.status(
                self.primary, primary.health, health.stale, self.timing.overruns, jitter_us,
                health.alarms,
            )  # fmt: skip
            frames.append(status)
        if health.update_per_input(now, conflicts) or schedule.frame_due(tick, "GwInputHealth"):
            frames.append(parts.status_codec.input_health(*health.per_input))
        if schedule.frame_due(tick, "GwCounters"):
            frames.append(parts.status_codec.counters(*self.counters.frames()))
        return frames

    def _payloads(self, tick: int, t_s: float) -> list[tuple[str, Payload | EstimateSample]]:
        base, schedule = self.parts.config.zenoh.base_key, self.parts.schedule
        payloads: list[tuple[str, Payload | EstimateSample]] = []
        if schedule.estimates_due(tick):
            self._sequence += 1
            payloads += [
                (estimate_key(base, name), self._estimate_sample(name, estimate, t_s))
                for name, estimate in self._latest.items()
            ]
        if schedule.status_due(tick):
            self._status_sequence += 1
            payloads.append((status_key(base), self.status(self._status_sequence)))
        return payloads

    def _estimate_sample(self, name: str, estimate: Estimate, t_s: float) -> EstimateSample:
        """The tick's part of an estimate payload: its lists, the rest off the loop's thread."""
        names = self.estimate_names(name)
        units = self._units.get(name)
        if units is None:
            units = self._units[name] = {n: unit_symbol(n) for n in names}
        return EstimateSample(
            t_s, self._sequence, name, int(estimate.health), names, estimate.values.tolist(),
            estimate.valid.tolist(), estimate.std.tolist(), units,
        )  # fmt: skip

    def status(self, seq: int = 0) -> StatusPayload:
        """The status now; ``seq`` its publication count (0: not published, a query's)."""
        health, now = self.parts.health, self._clock()
        return StatusPayload(
            version=SCHEMA_VERSION,
            t_s=now - self.started_s,
            seq=seq,
            primary=self.primary,
            observers=self.parts.bank.names,
            health={n: int(e.health) for n, e in self._latest.items()},
            stale_inputs=health.frames_of(health.stale),
            foreign_sender=bool(health.alarms & FOREIGN_SENDER_ALARM),
            kernel_drops=bool(health.alarms & KERNEL_DROPS_ALARM),
            input_conflicts=health.conflicting_inputs(now),
            implausible_inputs=health.implausible_inputs(now),
            loop=LoopStatus(
                rate_hz=self.parts.config.loop.rate_hz,
                overruns=self.timing.overruns,
                last_lateness_us=1e6 * self.timing.last_lateness_s,
            ),
            counters=self.counters.payload(),
        )

    def describe(self) -> InfoPayload:
        """The configuration and the status, for the Zenoh queryable."""
        return InfoPayload(
            version=SCHEMA_VERSION,
            config=msgspec.to_builtins(asdict(self.parts.config), enc_hook=str),
            status=self.status(),
        )

    def command(self, reading: Reading) -> str | None:
        """Obey a ``GwCommand`` the guard lets through (at the next tick); else the reason."""
        signals = dict(zip(reading.channels, reading.values, strict=True))
        decided = self.parts.guard.check(
            bool(signals["command.reset"]),
            int(signals["command.select"]),
            int(signals["command.freshness"]),
            int(signals["command.mac"]),
            self._clock(),
        )
        if isinstance(decided, str):
            return decided
        if decided.reset:
            self._pending_reset = True
        if decided.select:
            self._pending_select = decided.select
        return None

    def _apply_commands(self) -> None:
        bank = self.parts.bank
        if self._pending_select is not None:
            code, self._pending_select = self._pending_select, None
            if bank.select(code, self.parts.modes):
                self._estimate_encoder = self.parts.estimate_encoder()
        if self._pending_reset:
            self._pending_reset = False
            bank.restart()
