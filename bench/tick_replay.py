"""One gateway tick's cost without the loop around it, and what idling between ticks adds.

Paper 1's rig frames (8 s, recorded from the rig emulator faster than real time) replayed
through the gateway with ekf-pe at 1 kHz (``Gateway.replay``: the receiver's checks, the
loop's ticks on the log's own clock; no sockets, no rig beside it), each tick
(``GatewayCore.step``: snapshot, checks, observer, frames) timed three ways in one run:

- **back to back** (the baseline): one tick straight after another, as a replay runs;
- **after a sleep**: each tick after ``time.sleep(0.8 ms)``, as the live loop idles most of
  its period waiting for the next deadline;
- **after a busy wait**: each tick after 0.8 ms of spinning on the clock.

The ratios say what the host charges a tick for the idle before it. Where an idle vCPU
halts at once (a virtual machine) or a core drops into a deep idle state, what the tick
touched is gone from the core's caches and predictors when it wakes, and the tick runs
slower by the ratio after a sleep; a busy wait keeps the core but not always the vCPU. The
live loop's tick work is about the replay's times that ratio (``docs/performance.md``).

``--json``: one JSON object on stdout (the text for people on stderr).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gc
import json
import re
import sys
import threading
import time
import tomllib
from collections.abc import Callable
from typing import Any

import can
import numpy as np

import railobs_gateway.core as core_module
from railobs_gateway.config import GatewayConfig, LoopSettings, ObserverEntry
from railobs_gateway.gateway import Gateway
from railobs_gateway.zenoh_settings import ZenohSettings
from railobs_sim.rig import RigEmulator
from railobs_sim.scenario import parse_scenario, resolve

SECONDS = 8.0
RATE_HZ = 1000.0
IDLE_S = 0.0008
"""The idle before each tick: a 1 kHz loop's period less a tick's work."""
WARM_UP_TICKS = 100


def rig_frames(seconds: float) -> list[can.Message]:
    """Paper 1's rig's frames over its first ``seconds``, in plant time."""
    path = resolve("paper1-case1")
    text = re.sub(r"(?m)^duration_s = .*$", f"duration_s = {seconds}", path.read_text(), count=1)
    scenario = parse_scenario(tomllib.loads(text), source=str(path))
    frames: list[can.Message] = []

    class Keep(can.Listener):
        def on_message_received(self, msg: can.Message) -> None:
            frames.append(msg)

    with can.Bus(interface="virtual", channel="tick-replay-rig") as bus:
        RigEmulator(scenario, bus, speed=50.0, listener=Keep()).run(threading.Event())
    return frames


def sleep() -> None:
    time.sleep(IDLE_S)


def busy_wait() -> None:
    until = time.perf_counter() + IDLE_S
    while time.perf_counter() < until:
        pass


def tick_times_us(frames: list[can.Message], before: Callable[[], None] | None) -> np.ndarray:
    """Each tick's time (µs) over a replay of ``frames``, ``before()`` run ahead of each."""
    times: list[float] = []
    step = core_module.GatewayCore.step

    def timed(self: core_module.GatewayCore, tick: int, now: float) -> Any:
        if before is not None:
            before()
        started = time.perf_counter()
        out = step(self, tick, now)
        times.append(time.perf_counter() - started)
        return out

    config = GatewayConfig(
        loop=LoopSettings(rate_hz=RATE_HZ),
        observers=(ObserverEntry("ekf-pe"),),
        zenoh=ZenohSettings(enabled=False),
    )
    core_module.GatewayCore.step = timed  # type: ignore[method-assign]
    try:
        with can.Bus(interface="virtual", channel="tick-replay") as bus:
            gateway = Gateway(config, bus)
            gc.collect()
            gc.freeze()  # as the live loop does after start-up
            gateway.replay(iter(frames))
            gc.unfreeze()
    finally:
        core_module.GatewayCore.step = step  # type: ignore[method-assign]
    return np.array(times[WARM_UP_TICKS:]) * 1e6


def main() -> None:
    as_json = sys.argv[1:] == ["--json"]
    if sys.argv[1:] not in ([], ["--json"]):
        sys.exit(f"usage: {sys.argv[0]} [--json]")
    say = (lambda *a: print(*a, file=sys.stderr)) if as_json else print
    frames = rig_frames(SECONDS)
    say(f"paper 1's rig, {SECONDS:g} s, {len(frames)} frames, ekf-pe at {RATE_HZ:g} Hz in replay")
    result: dict[str, float] = {}
    baseline = None
    for label, before in (
        ("back_to_back", None),
        ("after_sleep", sleep),
        ("after_busy_wait", busy_wait),
    ):
        times = tick_times_us(frames, before)
        p50, p99 = float(np.percentile(times, 50)), float(np.percentile(times, 99))
        baseline = p50 if baseline is None else baseline
        result |= {f"{label}_p50_us": p50, f"{label}_p99_us": p99, f"{label}_ratio": p50 / baseline}
        say(f"  tick {label.replace('_', ' ')}: p50 {p50:.0f} us, p99 {p99:.0f} us, "
            f"p50 {p50 / baseline:.2f}x back to back")  # fmt: skip
    if as_json:
        print(json.dumps(result))


if __name__ == "__main__":
    main()
