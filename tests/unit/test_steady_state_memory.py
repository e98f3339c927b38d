"""The gateway's tick allocates nothing that stays: over 10,000 ticks of paper 1's rig at
1 kHz, after a warm-up, the memory Python has allocated does not grow.

The core is stepped on the rig's recorded frames (every frame through the receiver's
checks into the store, as the live loop takes them), the CAN frames and the Zenoh payloads
built each tick and dropped, as the publishers drop them once sent."""

from __future__ import annotations

import gc
import threading
import tracemalloc

import can

from railobs_gateway.config import GatewayConfig, LoopSettings, ObserverEntry
from railobs_gateway.core import GatewayCore
from railobs_gateway.parts import build_parts
from railobs_gateway.receiver import Receiver
from railobs_sim.rig import RigEmulator
from railobs_sim.scenario import load_scenario

RATE_HZ = 1000.0
WARM_UP_TICKS = 2000
MEASURED_TICKS = 10_000
GROWTH_BYTES = 64 * 1024
"""What 10,000 ticks may leave behind. The live set moves by some 20 kB as the observers
rebind their state arrays (measured: +19, +1, -5 kB over three runs of 5,000 ticks); the
smallest leak, one float a tick, would be 240 kB."""


def _recorded() -> list[can.Message]:
    frames: list[can.Message] = []

    class Recorder(can.Listener):
        def on_message_received(self, msg: can.Message) -> None:
            frames.append(msg)

    with can.Bus(interface="virtual", channel="steady-state-memory") as bus:
        RigEmulator(load_scenario("paper1-case1"), bus, speed=1e6, listener=Recorder()).run(
            threading.Event()
        )
    return frames


def test_ten_thousand_ticks_leave_no_memory_behind() -> None:
    scenario = load_scenario("paper1-case1")
    entry = ObserverEntry(
        "ekf-mu",
        initial_speed_mps=scenario.observer_initial_speed_mps(),
        initial_mu0=scenario.observer_initial_mu0(),
    )
    parts = build_parts(GatewayConfig(loop=LoopSettings(rate_hz=RATE_HZ), observers=(entry,)))
    core = GatewayCore(parts, zenoh=True, clock=lambda: 0.0)
    with can.Bus(interface="virtual", channel="steady-state-memory-gateway") as bus:
        receiver = Receiver(
            bus, parts.decoder, parts.store, core.counters, core.command, lambda: 0.0,
            threading.Event(), second_senders=parts.second,
        )  # fmt: skip
        frames = iter(_recorded())
        first = next(frames)
        start_s, pending = first.timestamp, first
        period_s = 1.0 / RATE_HZ
        built = 0

        def tick(k: int) -> None:
            nonlocal pending, built
            now = k * period_s
            while pending is not None and pending.timestamp - start_s <= now:
                receiver.handle(pending, pending.timestamp - start_s)
                pending = next(frames, None)
            out = core.step(k, now)
            built += len(out.frames) + len(out.payloads)

        for k in range(1, WARM_UP_TICKS + 1):
            tick(k)
        tracemalloc.start()
        try:
            gc.collect()  # what stays, not garbage the collector has yet to reach
            before = tracemalloc.take_snapshot()
            for k in range(WARM_UP_TICKS + 1, WARM_UP_TICKS + MEASURED_TICKS + 1):
                tick(k)
            gc.collect()
            after = tracemalloc.take_snapshot()
        finally:
            tracemalloc.stop()
    assert pending is not None, "the recording ended before the measured ticks did"
    assert core.counters.used > 2 * MEASURED_TICKS and built > MEASURED_TICKS  # it ran
    growth = after.compare_to(before, "filename")
    grown = sum(stat.size_diff for stat in growth)
    largest = sorted(growth, key=lambda stat: -stat.size_diff)[:5]
    assert grown < GROWTH_BYTES, "\n".join(str(stat) for stat in largest)
