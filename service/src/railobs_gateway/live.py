"""The live driver: the core on a real bus at a fixed rate, in the caller's thread.

The loop wakes on monotonic deadlines (:class:`~.ratekeeper.RateKeeper`), takes what the
socket holds into the latest-value store (``loop.receiver``: in the loop, the default; a
receive thread; or a process of its own, :mod:`~.receiver_process`), steps the core, and
hands its frames and payloads to the CAN and Zenoh publishers, which send from their own
threads (as the learnt wheel radii are kept in ``calibration.file``, :mod:`~.radius_file`).
Under systemd it says when it is ready and feeds the watchdog from the loop, so a stalled
loop starves it.
"""

from __future__ import annotations

import functools
import gc
import math
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
from can.interfaces.socketcan import SocketcanBus, constants

from railobs.canbus.busload import SATURATED_FPS
from railobs.canbus.listening import listen_only_to
from railobs.observers import Estimate
from railobs_gateway.config import Receiving
from railobs_gateway.core import GatewayCore, TickOutput
from railobs_gateway.counters import Counters
from railobs_gateway.publishers import CanPublisher, SentFrames, ZenohPublisher
from railobs_gateway.radius_file import RadiusKeeper
from railobs_gateway.ratekeeper import RateKeeper
from railobs_gateway.receiver import Receiver
from railobs_gateway.receiver_process import ReceiverProcess
from railobs_gateway.systemd import Notifier

DRAIN_BUS_SHARE = 4.0
DRAIN_MIN_FRAMES = 16
"""Receiving in the loop, a tick takes at most four times what a saturated bus carries in a
period (and at least 16 frames); the rest waits in the kernel for the next tick. Twice a
saturated bus left a tick no room to catch up after a late one: fed twice a saturated bus at
1 kHz, the socket dropped 6 % of the frames; at four times, none (``bench/gateway_ingest.py``)."""
LATE_PERIODS = 5
"""A tick's frames that cannot leave within this many loop periods are not sent."""

EstimateSink = Callable[[float, str, Estimate], None]
"""Called with ``(plant time, observer, estimate)`` for every observer each tick."""


def run_live(
    core: GatewayCore,
    bus: can.BusABC,
    stop: threading.Event,
    *,
    zenoh_session: Any = None,
    on_estimates: EstimateSink | None = None,
    clock: Callable[[], float],
) -> Counters:
    """Run until ``stop`` is set; the publishers send what they hold before this returns."""
    parts, counters, rate_hz = core.parts, core.counters, core.parts.config.loop.rate_hz
    receiving = parts.config.loop.receiver
    most = max(DRAIN_MIN_FRAMES, math.ceil(DRAIN_BUS_SHARE * SATURATED_FPS / rate_hz))
    receiver = child = None
    if receiving is Receiving.PROCESS:
        child = _receiver_process(core, bus)
        sent: SentFrames = child.sent
    else:
        in_kernel = isinstance(bus, SocketcanBus)
        hears = listen_only_to(bus, parts.received_ids(), in_kernel=in_kernel)
        receiver = Receiver(
            bus, parts.decoder, parts.store, counters, core.command, clock, stop,
            parts.config.loop.time_scale, parts.second, hears,
        )  # fmt: skip
        sent = parts.second.sent
        if receiving is Receiving.THREAD:
            receiver.start()
    in_loop = receiver if receiving is Receiving.LOOP else None
    idle = None if in_loop is None else functools.partial(in_loop.receive_until, most=most)
    # A frame at a time in the spin: a flood cannot push the tick past its deadline by more.
    spin = None if in_loop is None else functools.partial(in_loop.drain, 1)
    can_out = CanPublisher(bus, counters, sent, LATE_PERIODS / rate_hz, kinds=parts.output_kinds())
    zenoh_out = None
    if zenoh_session is not None:
        declare = functools.partial(parts.config.zenoh.declare_publisher, zenoh_session)
        zenoh_out = ZenohPublisher(zenoh_session, counters, declare)
    can_out.start()
    if zenoh_out is not None:
        zenoh_out.start()
    radii = _radius_keeper(core)
    if radii is not None:
        radii.start()
    # Everything built so far lives as long as the loop: out of the collector's scans, so
    # that a collection in the loop walks only what the ticks allocate.
    gc.collect()
    gc.freeze()
    keeper = RateKeeper(rate_hz, clock)
    core.timing, core.started_s = keeper, keeper.start_s
    core.zenoh = zenoh_out is not None
    systemd = Notifier()
    systemd.notify("READY=1")
    fed_s = keeper.start_s
    try:
        while not stop.is_set():
            now = keeper.wait(idle, spin)
            if in_loop is not None:  # what came in the last moments of the wait
                in_loop.drain(most)
            elif child is not None:
                child.update(counters, parts.second, core.command)
            _hand_out(core.step(keeper.tick, now), on_estimates, can_out, zenoh_out)
            watchdog_s = systemd.watchdog_interval_s
            if watchdog_s is not None and now - fed_s >= watchdog_s:
                systemd.notify("WATCHDOG=1")
                fed_s = now
    finally:
        systemd.notify("STOPPING=1")
        stop.set()
        if child is not None:  # it takes what the kernel still holds, then its counts
            child.close(counters, second=parts.second, on_command=core.command)
        elif in_loop is not None:  # what the kernel still holds arrived before the stop
            while in_loop.drain(most):
                pass
        elif receiver is not None:
            receiver.join(timeout=5.0)
        can_out.close()
        if zenoh_out is not None:
            zenoh_out.close()
        if radii is not None:
            radii.close()
        counters.overruns = keeper.overruns
        gc.unfreeze()
    return counters


def _receiver_process(core: GatewayCore, bus: can.BusABC) -> ReceiverProcess:
    """The receiver in a process of its own, the core reading the store it fills; the
    loop's own socket only sends (on SocketCAN it takes nothing in; elsewhere what it is
    handed goes unread)."""
    parts = core.parts
    child = ReceiverProcess(
        parts.config, parts.store.channels, parts.channel_map.input_frames,
        parts.second.own_ids, parts.received_ids(), bool(getattr(bus, "fd", False)),
    )  # fmt: skip
    core.store = child.store
    if isinstance(bus, SocketcanBus):  # no filter at all: the kernel hands it nothing
        bus.socket.setsockopt(constants.SOL_CAN_RAW, constants.CAN_RAW_FILTER, b"")
    return child


def _radius_keeper(core: GatewayCore) -> RadiusKeeper | None:
    """The writer of the learnt radii to ``calibration.file``, where the config names one."""
    parts = core.parts
    calibration = parts.config.calibration
    if calibration.file is None:
        return None
    return RadiusKeeper(
        Path(calibration.file), parts.plant.name, parts.bank.observers, calibration.save_interval_s
    )


def _hand_out(
    out: TickOutput,
    on_estimates: EstimateSink | None,
    can_out: CanPublisher,
    zenoh_out: ZenohPublisher | None,
) -> None:
    """One tick's estimates to the sink, its frames to CAN and its payloads to Zenoh."""
    if on_estimates is not None:
        for name, estimate in out.estimates.items():
            on_estimates(out.t_s, name, estimate)
    if out.frames:
        can_out.publish(out.frames)
    if zenoh_out is not None:
        for key, payload in out.payloads:
            zenoh_out.publish(key, payload)
