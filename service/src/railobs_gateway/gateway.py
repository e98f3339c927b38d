"""The gateway: CAN in, observers at a fixed rate, estimates out on CAN and Zenoh.

Threads: the loop (the caller's thread) wakes on monotonic deadlines, takes
what the socket holds into the latest-value store (``loop.receive_in_loop``,
the default; else a receive thread fills it), gives every observer the store's
latest inputs and measurements with their ages, and hands estimates to the
CAN and Zenoh publishers, which send from their own threads. The first
observer of the configuration is the one whose estimates go on CAN (or the
one a ``GwCommand`` selects); every observer goes on Zenoh.

Output cadence: each output frame at its DBC cycle time (whole loop ticks),
``GwStatus`` also at once when an input goes stale or comes back; Zenoh
estimates at ``zenoh.publish_rate_hz``, the status at ``zenoh.status_rate_hz``.
"""

from __future__ import annotations

import functools
import gc
import math
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, Protocol

import can
import numpy as np

from railobs.canbus.busload import DEFAULT_BITRATE_BPS, LOAD_BUDGET, SATURATED_FPS
from railobs.canbus.codec import EstimateEncoder, FrameDecoder, FrameEncoder, Reading
from railobs.canbus.mapping import (
    STATUS_FRAMES_SENT,
    BusMapping,
    load_mapping,
    plant_bus_load,
    shipped_mapping,
)
from railobs.config import ConfigError
from railobs.observers import Estimate, ObserverSettings
from railobs.plants import load_plant
from railobs_gateway.commands import CommandGuard, read_key_file
from railobs_gateway.config import GatewayConfig
from railobs_gateway.counters import Counters
from railobs_gateway.keys import estimate_key, status_key
from railobs_gateway.observer_bank import ObserverBank
from railobs_gateway.plausibility import RateCheck
from railobs_gateway.publishers import CanPublisher, ZenohPublisher
from railobs_gateway.ratekeeper import RateKeeper
from railobs_gateway.receiver import COMMAND_FRAME, Receiver, SecondSenders, kernel_filters
from railobs_gateway.schedule import OutputSchedule
from railobs_gateway.status_codec import (
    FOREIGN_SENDER,
    INPUT_CONFLICT,
    KERNEL_DROPS,
    StatusCodec,
    checked_plant_map,
)
from railobs_gateway.store import LatestValues
from railobs_gateway.systemd import Notifier

STALE_GRACE_PERIODS = 2
"""A frame is stale once it is this many loop periods later than its cycle time."""
ALARM_HOLD_S = 1.0
"""How long ``ForeignSender``, ``InputConflict`` and ``KernelDrops`` stay set after the last
sign of a second sender or of a kernel drop (wall seconds, **assumed**): long enough for a
controller polling at 10 Hz to see it."""
RECONVERGE_S = 1.0
"""How long after a second sender on an input has gone nothing is valid yet (wall seconds,
**assumed**): the observers take the channel in again. After a second without it, ekf-pe
was 5 sigma off when valid at once, ~4 sigma after its 0.25 s settling time."""
FRESH_AGAIN_CYCLES = 5
"""A stale frame is fresh again once it has kept its deadline this many cycles in a row
(**assumed**): without it the flag flapped 254 times in 26 s under ordinary jitter."""
DRAIN_BUS_SHARE = 4.0
DRAIN_MIN_FRAMES = 16
"""Receiving in the loop, a tick takes at most four times what a saturated bus carries in a
period (and at least 16 frames); the rest waits in the kernel for the next tick. Twice a
saturated bus left a tick no room to catch up after a late one: fed twice a saturated bus at
1 kHz, the socket dropped 6 % of the frames; at four times, none (``bench/gateway_ingest.py``)."""
LATE_PERIODS = 5
"""A tick's frames that cannot leave within this many loop periods are not sent."""
UNITS = (("_radps", "rad/s"), ("_mps", "m/s"), ("_n", "N"), ("_nm", "N m"), ("_bar", "bar"))


def bus_mapping(config: GatewayConfig) -> BusMapping:
    """The mapping the config names (``bus.mapping``), or the shipped rig's."""
    return load_mapping(Path(config.bus.mapping)) if config.bus.mapping else shipped_mapping()


def unit_of(estimate: str) -> str:
    for suffix, unit in UNITS:
        if estimate.endswith(suffix):
            return unit
    return "1"


class FrameSink(Protocol):
    """Where a tick's output frames go: the CAN publisher live, :class:`_Discard` in replay."""

    def publish(self, frames: list[tuple[int, bytes]]) -> None: ...


class _Discard:
    """A stand-in for the CAN publisher when replaying: counts the frames and keeps them."""

    def __init__(self, counters: Counters) -> None:
        self._counters = counters
        self.now_s = 0.0
        self.frames: list[tuple[float, int, bytes]] = []

    def publish(self, frames: list[tuple[int, bytes]]) -> None:
        self._counters.can_published += len(frames)
        self.frames += [(self.now_s, frame_id, data) for frame_id, data in frames]


class Gateway:
    def __init__(
        self,
        config: GatewayConfig,
        bus: can.BusABC,
        *,
        clock: Callable[[], float] = time.monotonic,
        on_estimates: Callable[[float, str, Estimate], None] | None = None,
        mapping: BusMapping | None = None,
    ) -> None:
        """``mapping``: the config's (:func:`bus_mapping`), when the caller has loaded it."""
        self.config = config
        self._bus = bus
        self._clock = clock
        self._on_estimates = on_estimates
        self.counters = Counters()
        mapping = bus_mapping(config) if mapping is None else mapping
        database = mapping.database
        self._database = database
        plant = load_plant(
            config.plant.name,
            config.plant_params,
            parameter_file=Path(config.plant.parameter_file)
            if config.plant.parameter_file
            else None,
            overrides_source="gateway config",
            overrides_prefix="plant.params",
        )
        self._plant = plant
        channel_map = checked_plant_map(mapping, plant.name)
        _check_bus_load(mapping, plant.name, config.bus.bitrate or DEFAULT_BITRATE_BPS)
        self._channel_map = channel_map
        self._status_frames = mapping.status_frames
        """Bit ``k`` of ``GwStatus.InputStale`` (and ``GwInputHealth``'s) is frame ``k`` here."""
        command_signals = {
            (COMMAND_FRAME, "Reset"): "command.reset",
            (COMMAND_FRAME, "SelectObserver"): "command.select",
            (COMMAND_FRAME, "Freshness"): "command.freshness",
            (COMMAND_FRAME, "Mac"): "command.mac",
        }
        receive_map = replace(channel_map, inputs={**channel_map.inputs, **command_signals})
        self._decoder = FrameDecoder(database, receive_map)
        channels = sorted(set(channel_map.inputs.values()))
        self._store = LatestValues(channels)
        self._rate_check = RateCheck(plant, channels)
        self._implausible_s: dict[str, float] = {}
        self._channels_of_frame = {
            frame: self._store.index_of(
                [channel for (of, _), channel in channel_map.inputs.items() if of == frame]
            )
            for frame in channel_map.input_frames
        }
        self._frame_of_channel = {
            int(i): frame for frame, indices in self._channels_of_frame.items() for i in indices
        }
        loop = config.loop
        self._scale = loop.time_scale
        self._settings = ObserverSettings(
            rate_hz=loop.rate_hz / loop.time_scale,
            max_measurement_age_s=loop.max_measurement_age_s,
            max_input_age_s=loop.max_input_age_s,
            max_prediction_s=loop.max_prediction_s,
            measurement_lag_s=loop.measurement_lag_s,
        )
        self._bank = ObserverBank(config.observers, plant, self._settings, self._store.index_of)
        self._encoder = FrameEncoder(database, channel_map.protections)
        mode_choices = database.get_message_by_name("GwStatus").get_signal_by_name("Mode").choices
        self._modes = {str(name): int(code) for code, name in (mode_choices or {}).items()}
        self._status_codec = StatusCodec(self._encoder, self._modes, self._status_frames)
        self._estimate_encoder = self._make_estimate_encoder()
        self._used_frames = [f for f in self._status_frames if f in channel_map.input_frames]
        # Each used frame's channels, one run each, for its age in one reduction a tick.
        runs = [self._channels_of_frame[f] for f in self._used_frames]
        self._age_channels = np.concatenate(runs) if runs else np.zeros(0, dtype=np.intp)
        self._age_starts = np.cumsum([0, *map(len, runs)])[:-1]
        # Overdue after its timeout in wall seconds: an emulated rig slowed down sends slower.
        timeouts_s = channel_map.timeouts_s
        self._stale_after_s = {
            name: timeouts_s[name] / loop.time_scale + STALE_GRACE_PERIODS / loop.rate_hz
            for name in self._used_frames
        }
        self._fresh_again_after_s = {
            name: FRESH_AGAIN_CYCLES * timeouts_s[name] / loop.time_scale
            for name in self._used_frames
        }
        self._fresh_since_s: dict[str, float] = {}
        own_outputs = [*self._estimate_encoder_frames(), *STATUS_FRAMES_SENT]
        self._schedule = OutputSchedule.build(
            database, own_outputs, loop.rate_hz, config.zenoh.publish_rate_hz,
            config.zenoh.status_rate_hz,
        )  # fmt: skip
        self._pending_reset = False
        self._pending_select: int | None = None
        self._second = SecondSenders(
            frozenset(database.get_message_by_name(n).frame_id for n in own_outputs)
        )
        self._alarm_mask = 0
        self._distrusted_until_s = -math.inf
        self._kernel_dropped_seen = 0
        self._kernel_drop_s = -math.inf
        self._guard = _command_guard(config, database.get_message_by_name(COMMAND_FRAME).frame_id)
        self._stale_mask = 0
        self._input_health_seen = (0, 0)
        self._latest: dict[str, Estimate] = {}
        self._sequence = 0
        self.keeper: RateKeeper | None = None
        self.replayed_frames: list[tuple[float, int, bytes]] = []
        self.started_s = clock()
        self._systemd = Notifier()
        self._watchdog_s = self._systemd.watchdog_interval_s

    def _make_estimate_encoder(self) -> EstimateEncoder:
        names = self._bank.primary.estimate_names
        return EstimateEncoder(self._encoder, self._channel_map, names)

    def estimate_names(self, observer: str) -> tuple[str, ...]:
        return self._bank.estimate_names(observer)

    @property
    def primary(self) -> str:
        return self._bank.primary.name

    def _estimate_encoder_frames(self) -> list[str]:
        """Every frame an estimate or its sigma may go out in: the mapping's, whichever
        observer is primary."""
        outputs = [*self._channel_map.outputs.values(), *self._channel_map.std_outputs.values()]
        return sorted({frame for frame, _ in outputs})

    def frame_ids_received(self) -> list[tuple[int, bool]]:
        """``(id, extended)`` of the inputs, the commands, and the gateway's own outputs (to
        hear a second sender)."""
        names = [*self._channel_map.input_frames, COMMAND_FRAME]
        messages = [self._database.get_message_by_name(n) for n in names]
        return [(m.frame_id, bool(m.is_extended_frame)) for m in messages] + [
            (i, False) for i in sorted(self._second.own_ids)
        ]

    def run(self, stop: threading.Event, zenoh_session: Any = None) -> Counters:
        """Run until ``stop`` is set; the publishers send what they hold before this returns."""
        self._bus.set_filters(kernel_filters(self.frame_ids_received()))
        receiver = Receiver(
            self._bus, self._decoder, self._store, self.counters, self._command, self._clock, stop,
            self._scale, self._second,
        )  # fmt: skip
        can_out = CanPublisher(
            self._bus, self.counters, self._second.sent, LATE_PERIODS / self.config.loop.rate_hz
        )
        zenoh_out = None if zenoh_session is None else ZenohPublisher(zenoh_session, self.counters)
        in_loop = self.config.loop.receive_in_loop
        most = max(
            DRAIN_MIN_FRAMES, math.ceil(DRAIN_BUS_SHARE * SATURATED_FPS / self.config.loop.rate_hz)
        )
        if not in_loop:
            receiver.start()
        idle = functools.partial(receiver.receive_until, most=most) if in_loop else None
        can_out.start()
        if zenoh_out is not None:
            zenoh_out.start()
        # Everything built so far lives as long as the loop: out of the collector's scans, so
        # that a collection in the loop walks only what the ticks allocate.
        gc.collect()
        gc.freeze()
        keeper = self.keeper = RateKeeper(self.config.loop.rate_hz, self._clock)
        self.started_s = keeper.start_s
        self._systemd.notify("READY=1")
        fed_s = keeper.start_s
        try:
            while not stop.is_set():
                now = keeper.wait(idle)
                if in_loop:  # what came in the last moments of the wait
                    receiver.drain(most)
                self._tick(keeper.tick, now, can_out, zenoh_out)
                if self._watchdog_s is not None and now - fed_s >= self._watchdog_s:
                    self._systemd.notify("WATCHDOG=1")  # from the loop: a stalled loop starves it
                    fed_s = now
        finally:
            self._systemd.notify("STOPPING=1")
            stop.set()
            if in_loop:  # what the kernel still holds arrived before the stop: count it too
                while receiver.drain(most):
                    pass
            else:
                receiver.join(timeout=5.0)
            can_out.close()
            if zenoh_out is not None:
                zenoh_out.close()
            self.counters.overruns = keeper.overruns
            gc.unfreeze()
        return self.counters

    def replay(self, messages: Iterable[can.Message], *, until_s: float | None = None) -> Counters:
        """Run over recorded frames as fast as possible, on the log's own clock.

        Tick ``k`` is at ``k T`` from the first frame; before it, every frame stamped at or
        before it goes through the receiver's checks into the store, arriving at its stamp.
        That is the latest-value view ``railobs eval`` gives an observer over the same log,
        so both give the same estimates. The output frames are counted, not sent (they are
        kept in :attr:`replayed_frames` as ``(tick time, frame id, data)``). With ``until_s``
        the ticks go on after the last frame, as a live loop's would when its inputs stop.
        """
        period = 1.0 / self.config.loop.rate_hz
        receiver = Receiver(
            self._bus, self._decoder, self._store, self.counters, self._command, self._clock,
            threading.Event(),
        )  # fmt: skip
        sink = _Discard(self.counters)
        self.replayed_frames = sink.frames
        self.started_s, start, tick = 0.0, None, 0
        for message in messages:
            start = message.timestamp if start is None else start
            at = message.timestamp - start
            while at > (tick + 1) * period + 1e-9:
                tick += 1
                sink.now_s = tick * period
                self._tick(tick, tick * period, sink, None)
            receiver.handle(message, at)
        while until_s is not None and (tick + 1) * period <= until_s + 1e-9:
            tick += 1
            sink.now_s = tick * period
            self._tick(tick, tick * period, sink, None)
        self.counters.ticks = tick
        return self.counters

    def _tick(
        self,
        tick: int,
        now: float,
        can_out: FrameSink,
        zenoh_out: ZenohPublisher | None,
    ) -> None:
        counters = self.counters
        counters.ticks += 1
        self._apply_commands()
        values, ages = self._store.snapshot(now)
        # A frame is as old as its oldest channel: a multiplexed frame's pages come in turn.
        frame_ages_s = np.maximum.reduceat(ages[self._age_channels], self._age_starts).tolist()
        # A second sender follows an input's counter: its values are not used, and nothing is
        # valid while it does (which estimates a forged channel would bend is the observer's
        # model, not the bus's; a forged wheel speed taken once bent ekf-pe's by 60 sigma),
        # nor for RECONVERGE_S once it has gone, while the observers take the channel in again.
        conflicts = self._conflicting_inputs(now)
        for frame in conflicts:
            ages[self._channels_of_frame[frame]] = math.inf
        if conflicts:
            self._distrusted_until_s = now + RECONVERGE_S
        ages = ages * self._scale
        t_s = (now - self.started_s) * self._scale
        for channel in self._rate_check(values, ages, t_s):
            ages[channel] = math.inf
            self._implausible_s[self._frame_of_channel[channel]] = now
        self.counters.implausible_samples = self._rate_check.refused
        for name, estimate in self._bank.step(t_s, values, ages).items():
            if now < self._distrusted_until_s:
                estimate.valid = np.zeros_like(estimate.valid)
            self._latest[name] = estimate
            if self._on_estimates is not None:
                self._on_estimates(t_s, name, estimate)
        primary = self._latest[self.primary]
        due = self._schedule.due(tick, self._estimate_encoder.frame_names)
        frames = (
            self._estimate_encoder.encode(primary.values, primary.valid, primary.std, due)
            if due
            else []
        )
        stale, alarms = self._stale_inputs(now, frame_ages_s), self._alarms(now, bool(conflicts))
        if (
            self._schedule.frame_due(tick, "GwStatus")
            or stale != self._stale_mask
            or alarms != self._alarm_mask
        ):
            frames.append(self._status_frame(primary, stale, alarms))
        self._stale_mask, self._alarm_mask = stale, alarms
        input_health = self._input_health(now, conflicts)
        if (
            self._schedule.frame_due(tick, "GwInputHealth")
            or input_health != self._input_health_seen
        ):
            frames.append(self._status_codec.input_health(*input_health))
        self._input_health_seen = input_health
        if self._schedule.frame_due(tick, "GwCounters"):
            frames.append(self._status_codec.counters(*self.counters.frames()))
        if frames:
            can_out.publish(frames)
        if zenoh_out is not None:
            if self._schedule.estimates_due(tick):
                self._sequence += 1
                for name, estimate in self._latest.items():
                    zenoh_out.publish(estimate_key(self.config.zenoh.base_key, name),
                                      self._estimate_payload(name, estimate, t_s))  # fmt: skip
            if self._schedule.status_due(tick):
                zenoh_out.publish(status_key(self.config.zenoh.base_key), self.status())

    def _stale_inputs(self, now: float, frame_ages_s: list[float]) -> int:
        """The stale mask, with hysteresis: a frame is stale as soon as it is overdue, and
        fresh again only once it has kept its deadline for ``FRESH_AGAIN_CYCLES`` cycles."""
        mask = self._stale_mask
        for name, age_s in zip(self._used_frames, frame_ages_s, strict=True):
            bit = 1 << self._status_frames.index(name)
            if age_s > self._stale_after_s[name]:
                mask |= bit
                self._fresh_since_s.pop(name, None)
            elif mask & bit:
                since = self._fresh_since_s.setdefault(name, now)
                if now - since >= self._fresh_again_after_s[name]:
                    mask &= ~bit
                    del self._fresh_since_s[name]
        return mask

    def _alarms(self, now: float, on_inputs: bool) -> int:
        """Within the hold: another node on the gateway's outputs, a second sender on an input
        (``on_inputs``), frames the kernel dropped before the gateway could read them."""
        dropped = self.counters.kernel_dropped
        if dropped > self._kernel_dropped_seen:
            self._kernel_dropped_seen, self._kernel_drop_s = dropped, now
        on_outputs = now - self._second.on_outputs_s <= ALARM_HOLD_S
        kernel = now - self._kernel_drop_s <= ALARM_HOLD_S
        return FOREIGN_SENDER * on_outputs + INPUT_CONFLICT * on_inputs + KERNEL_DROPS * kernel

    def _conflicting_inputs(self, now: float) -> list[str]:
        """The input frames a second sender followed within the hold (a copy: the receiver
        writes the table)."""
        seen = dict(self._second.on_inputs_s)
        return sorted(name for name, t in seen.items() if now - t <= ALARM_HOLD_S)

    def _implausible_inputs(self, now: float) -> list[str]:
        """The input frames a speed in which moved faster than the plant can, within the
        hold."""
        return sorted(f for f, t in self._implausible_s.items() if now - t <= ALARM_HOLD_S)

    def _input_health(self, now: float, conflicts: list[str]) -> tuple[int, int]:
        """Per input frame (``InputStale``'s bits): a second sender, an implausible speed."""
        codec = self._status_codec
        return codec.mask(conflicts), codec.mask(self._implausible_inputs(now))

    def _status_frame(self, primary: Estimate, stale: int, alarms: int) -> tuple[int, bytes]:
        keeper = self.keeper
        jitter_us = keeper.take_max_lateness() * 1e6 if keeper else 0.0
        overruns = keeper.overruns if keeper else 0
        return self._status_codec.status(
            self.primary, primary.health, stale, overruns, jitter_us, alarms
        )

    def _estimate_payload(self, name: str, estimate: Estimate, t_s: float) -> dict[str, Any]:
        names = self.estimate_names(name)
        values, valid = estimate.values.tolist(), estimate.valid.tolist()
        return {
            "t_s": t_s,
            "seq": self._sequence,
            "observer": name,
            "health": int(estimate.health),
            "values": {
                n: (v if ok and math.isfinite(v) else None)
                for n, v, ok in zip(names, values, valid, strict=True)
            },
            "valid": dict(zip(names, map(bool, valid), strict=True)),
            "std": {
                n: (sigma if math.isfinite(sigma) else None)
                for n, sigma in zip(names, estimate.std.tolist(), strict=True)
            },
            "units": {n: unit_of(n) for n in names},
        }

    def status(self) -> dict[str, Any]:
        keeper = self.keeper
        stale = self._status_codec.frames_of(self._stale_mask)
        now = self._clock()
        return {
            "t_s": (now - self.started_s),
            "primary": self.primary,
            "observers": self._bank.names,
            "health": {n: int(e.health) for n, e in self._latest.items()},
            "stale_inputs": stale,
            "foreign_sender": bool(self._alarm_mask & FOREIGN_SENDER),
            "kernel_drops": bool(self._alarm_mask & KERNEL_DROPS),
            "input_conflicts": self._conflicting_inputs(now),
            "implausible_inputs": self._implausible_inputs(now),
            "loop": {
                "rate_hz": self.config.loop.rate_hz,
                "overruns": keeper.overruns if keeper else 0,
                "last_lateness_us": 1e6 * getattr(keeper, "last_lateness_s", 0.0),
            },
            "counters": self.counters.as_dict(),
        }

    def describe(self) -> dict[str, Any]:
        """The configuration and the status, for the Zenoh queryable."""
        return {"config": asdict(self.config), "status": self.status()}

    def _command(self, reading: Reading) -> str | None:
        """Obey a ``GwCommand`` the guard lets through (at the next tick); else the reason."""
        signals = dict(zip(reading.channels, reading.values, strict=True))
        decided = self._guard.check(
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
        if self._pending_select is not None:
            code, self._pending_select = self._pending_select, None
            if self._bank.select(code, self._modes):
                self._estimate_encoder = self._make_estimate_encoder()
        if self._pending_reset:
            self._pending_reset = False
            self._bank.restart()


def _command_guard(config: GatewayConfig, frame_id: int) -> CommandGuard:
    """The guard of ``config.commands``; its key is read once, here, at start-up."""
    settings = config.commands
    key = None
    if settings.enabled and settings.key_file is not None:
        key = read_key_file(Path(settings.key_file), "gateway config")
    return CommandGuard(
        frame_id,
        key,
        settings.max_per_s,
        settings.freshness_window,
        None if settings.freshness_file is None else Path(settings.freshness_file),
    )


def _check_bus_load(mapping: BusMapping, plant: str, bitrate_bps: float) -> None:
    """The plant's cyclic frames must fit the bus-load budget at the bus's bit rate."""
    load = plant_bus_load(mapping, plant, bitrate_bps)
    if load > LOAD_BUDGET:
        raise ConfigError(
            mapping.source, "plants", f"{plant}'s cyclic frames take {100 * load:.1f} % of "
            f"{bitrate_bps / 1e6:g} Mbit/s; the budget is {100 * LOAD_BUDGET:.0f} %",
        )  # fmt: skip
