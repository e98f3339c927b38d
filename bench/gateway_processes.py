"""The gateway's loop against a bare loop on the same deadlines, with the rig in another process,
and the causal latency from each wheel frame's arrival to the estimate computed from it.

Separate processes on this host, python-can's ``udp_multicast`` on loopback between the rig and
the gateway (the VM's vcan is emulated, too slow for timing: ``tests/system`` checks the same
processes there for correctness):

- **bare loop** (the baseline): the gateway's ``RateKeeper`` on the same deadlines, beside the
  same rig, in a process of its own with nothing to do;
- **gateway**: ekf-pe on paper 1's rig (``railobs-sim rig`` in its own process), with a receive
  thread or receiving in its loop (the default), under load also at ``SCHED_FIFO``; the
  loop's lateness and overruns, each tick's work (µs, the loop's own cost per tick);
- **causal latency**: the gateway process stamps each wheel frame as its receiver takes it and
  each tick as it starts and ends (``CLOCK_MONOTONIC``); a frame's latency runs from its arrival
  to the end of the first tick that started after it, the tick whose estimate it is in.

Each pair runs idle and then beside a CPU hog on every core (the host's load stated); the
figures that matter are the gateway's against the bare loop's in the same conditions, as
ratios.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import json
import multiprocessing
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

SECONDS = 8.0
WARM_UP_TICKS = 50
GROUP = "239.74.163.{}"
WHEEL_FRAME = "RigWheelSpeed12"
FIFO_PRIORITY = 50
KINDS = {
    "thread": "receive thread",
    "loop": "receiving in the loop",
    "fifo": "receiving in the loop, SCHED_FIFO",
}


def _lateness_figures(lateness_s: list[float], overruns: int, ticks: int) -> dict[str, float]:
    late = np.array(lateness_s[WARM_UP_TICKS:]) * 1e6
    return {
        "p50_us": float(np.percentile(late, 50)),
        "p99_us": float(np.percentile(late, 99)),
        "max_us": float(late.max()),
        "overruns": float(overruns),
        "ticks": float(ticks),
    }


def bare_loop(rate_hz: float, seconds: float) -> dict[str, float]:
    """The baseline: the rate keeper alone, on the gateway's deadlines."""
    from railobs_gateway.ratekeeper import RateKeeper

    keeper = RateKeeper(rate_hz)
    lateness = []
    while keeper.tick * keeper.period_s < seconds:
        keeper.wait()
        lateness.append(keeper.last_lateness_s)
    return _lateness_figures(lateness, keeper.overruns, keeper.tick)


def gateway_loop(
    rate_hz: float, seconds: float, group: str, in_loop: bool, fifo: bool = False
) -> dict[str, float]:
    """The gateway on ``group``, its loop, its ticks' work and the causal latency stamped;
    ``in_loop``: receiving on the loop's thread (``loop.receive_in_loop``); ``fifo``: at
    ``SCHED_FIFO`` priority :data:`FIFO_PRIORITY` (``[realtime] priority``)."""
    import can

    import railobs_gateway.gateway as gateway_module
    from railobs.canbus.database import load_database
    from railobs_gateway import realtime
    from railobs_gateway.config import (
        GatewayConfig,
        LoopSettings,
        ObserverEntry,
        RealtimeSettings,
        ZenohSettings,
    )
    from railobs_gateway.gateway import Gateway
    from railobs_gateway.ratekeeper import RateKeeper
    from railobs_gateway.receiver import Receiver

    wheel_id = load_database().get_message_by_name(WHEEL_FRAME).frame_id
    lateness: list[float] = []
    arrivals: list[float] = []
    ticks: list[tuple[float, float]] = []

    class StampingKeeper(RateKeeper):
        def wait(self) -> float:
            deadline = super().wait()
            lateness.append(self.last_lateness_s)
            return deadline

    handle, tick = Receiver.handle, Gateway._tick

    def stamped_handle(self: Receiver, message: can.Message, arrival_s: float) -> None:
        if message.arbitration_id == wheel_id:
            arrivals.append(time.monotonic())
        handle(self, message, arrival_s)

    def stamped_tick(self: Gateway, *args: Any) -> None:
        started = time.monotonic()
        tick(self, *args)
        ticks.append((started, time.monotonic()))

    gateway_module.RateKeeper = StampingKeeper  # type: ignore[misc]
    Receiver.handle = stamped_handle  # type: ignore[method-assign]
    Gateway._tick = stamped_tick  # type: ignore[method-assign]
    config = GatewayConfig(
        loop=LoopSettings(rate_hz=rate_hz, receive_in_loop=in_loop),
        observers=(ObserverEntry("ekf-pe", initial_speed_mps=0.1, initial_mu0=0.3),),
        zenoh=ZenohSettings(enabled=False),
    )
    with can.Bus(interface="udp_multicast", channel=group) as bus:  # the rig's port, the default
        gateway = Gateway(config, bus)
        stop = threading.Event()
        threading.Timer(seconds, stop.set).start()
        realtime.apply(RealtimeSettings(priority=FIFO_PRIORITY if fifo else 0))
        gateway.run(stop)
    figures = _lateness_figures(lateness, gateway.counters.overruns, gateway.counters.ticks)
    work = np.array([end - start for start, end in ticks[WARM_UP_TICKS:]]) * 1e6
    starts = np.array([start for start, _ in ticks])
    ends = np.array([end for _, end in ticks])
    taken = np.searchsorted(starts, np.array(arrivals), side="left")
    inside = taken < len(ticks)
    latency = (ends[taken[inside]] - np.array(arrivals)[inside]) * 1e3
    figures.update(
        work_p99_us=float(np.percentile(work, 99)),
        work_max_us=float(work.max()),
        latency_p50_ms=float(np.percentile(latency, 50)),
        latency_p99_ms=float(np.percentile(latency, 99)),
        latency_max_ms=float(latency.max()),
        wheel_frames=float(len(arrivals)),
        received=float(gateway.counters.received),
    )
    return figures


def _child(kind: str, rate_hz: float, group: str) -> dict[str, float]:
    """Run one loop (``bare``, ``thread``: the gateway with its receive thread, ``loop``: the
    gateway receiving in its loop) in a fresh interpreter (its own GIL), its figures as JSON."""
    with tempfile.NamedTemporaryFile("r", suffix=".json") as out:
        command = [sys.executable, __file__, kind, str(rate_hz), group, out.name]
        subprocess.run(command, check=True)
        return json.loads(Path(out.name).read_text())  # type: ignore[no-any-return]


def _rig(group: str) -> subprocess.Popen[bytes]:
    rig = Path(sys.executable).parent / "railobs-sim"
    return subprocess.Popen(
        [str(rig), "rig", "paper1-case1", "-i", "udp_multicast", "-c", group],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip


def _fifo_allowed() -> bool:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
    except PermissionError:
        return False
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return True


def _hog() -> None:
    while True:
        pass


def _beside_a_rig(kind: str, rate_hz: float, group: str) -> dict[str, float]:
    """``kind``'s figures while paper 1's rig runs in its own process on ``group``."""
    rig = _rig(group)
    try:
        return _child(kind, rate_hz, group)
    finally:
        rig.terminate()
        rig.wait(timeout=30)


def measure(rate_hz: float, group: str, kinds: Sequence[str]) -> dict[str, dict[str, float]]:
    """The bare loop and each gateway ``kinds`` (``thread``, ``loop``), each beside a rig of
    its own."""
    return {kind: _beside_a_rig(kind, rate_hz, group) for kind in ("bare", *kinds)}


def _report(rate_hz: float, load: str, figures: dict[str, dict[str, float]]) -> None:
    period_ms = 1e3 / rate_hz
    bare = figures["bare"]
    print(
        f"  {rate_hz:5.0f} Hz, {load}: bare loop beside the rig: lateness p99 "
        f"{bare['p99_us']:.0f} us (max {bare['max_us']:.0f}), overruns {bare['overruns']:.0f} of "
        f"{bare['ticks']:.0f}"
    )
    for kind, gw in figures.items():
        if kind == "bare":
            continue
        where = KINDS[kind]
        print(
            f"    gateway, {where}: lateness p99 {gw['p99_us']:.0f} us "
            f"({gw['p99_us'] / max(bare['p99_us'], 1.0):.2f}x the bare loop's; max "
            f"{gw['max_us']:.0f}), overruns {gw['overruns']:.0f} of {gw['ticks']:.0f} "
            f"({100 * gw['overruns'] / gw['ticks']:.2f} %); tick work p99 {gw['work_p99_us']:.0f}"
            f" us, max {gw['work_max_us']:.0f}; wheel frame to the end of the tick that used it "
            f"p50 {gw['latency_p50_ms']:.2f} ms, p99 {gw['latency_p99_ms']:.2f} ms "
            f"({gw['latency_p99_ms'] / (period_ms + 0.5):.2f}x a period + 0.5 ms), max "
            f"{gw['latency_max_ms']:.2f} ms"
        )


def main() -> None:
    cores = os.cpu_count() or 1
    print(
        f"gateway and rig as separate processes over udp_multicast on loopback, ekf-pe, "
        f"{SECONDS:.0f} s each, {cores} cores; the baseline is a bare loop on the same deadlines "
        "beside the same rig"
    )
    fifo = ("fifo",) if _fifo_allowed() else ()
    if not fifo:
        print("  (SCHED_FIFO is not allowed here: its figures are left out)")
    for k, rate in enumerate((500.0, 1000.0)):
        _report(rate, "idle host", measure(rate, GROUP.format(10 + k), ("thread", "loop")))
        hogs = [multiprocessing.Process(target=_hog, daemon=True) for _ in range(cores)]
        for hog in hogs:
            hog.start()
        try:
            loaded = measure(rate, GROUP.format(20 + k), ("thread", "loop", *fifo))
        finally:
            for hog in hogs:
                hog.kill()
        _report(rate, f"{cores} CPU hogs", loaded)


if __name__ == "__main__":
    if len(sys.argv) == 5:
        kind, rate, group, out = sys.argv[1:]
        figures = (
            bare_loop(float(rate), SECONDS)
            if kind == "bare"
            else gateway_loop(float(rate), SECONDS, group, kind != "thread", kind == "fifo")
        )
        Path(out).write_text(json.dumps(figures))
    else:
        main()
