"""The gateway's loop timing, CPU use, latency and input capacity, on this host.

python-can's virtual bus in process (the kernel here has no CAN; the VM's
vcan runs under software emulation, far too slow for timing): the rig
emulator, the gateway and a tap share one interpreter, which makes these
figures pessimistic against separate processes on SocketCAN.

- loop lateness (tick start after its deadline), p50 / p99, at 500 Hz and
  1 kHz with ekf-pe on paper 1's rig, and the loop's overruns;
- CPU use of the whole process, as a share of one core, against the rig
  emulator alone (the baseline, measured in the same run);
- latency: for each estimate frame the gateway sends, the time since the
  newest wheel-speed frame on the bus before it (how old the freshest input
  behind an estimate is; the estimate frames themselves go out every 10 ms),
  p50 / p99;
- input capacity: frames a second the gateway takes in, without a backlog,
  against the ~7,400 frames/s a saturated 1 Mbit/s classic CAN bus carries.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import threading
import time
import tomllib
from typing import Any, ClassVar

import can
import numpy as np

import railobs_gateway.live as live_module
from railobs.canbus.busload import SATURATED_FPS
from railobs.canbus.codec import FrameEncoder
from railobs.canbus.database import load_database
from railobs_gateway.config import GatewayConfig, LoopSettings, ObserverEntry
from railobs_gateway.gateway import Gateway
from railobs_gateway.ratekeeper import RateKeeper
from railobs_gateway.zenoh_settings import ZenohSettings
from railobs_sim.rig import RigEmulator
from railobs_sim.scenario import parse_scenario, resolve

DURATION_S = 6.0
DATABASE = load_database()


class RecordingKeeper(RateKeeper):
    lateness_s: ClassVar[list[float]] = []

    def wait(self, *how: Any) -> float:
        """The rate keeper's wait, as the loop asks it (its idle and spin), recorded."""
        deadline = super().wait(*how)
        RecordingKeeper.lateness_s.append(self.last_lateness_s)
        return deadline


def scenario(duration_s: float):  # type: ignore[no-untyped-def]
    path = resolve("paper1-case1")
    document = tomllib.loads(path.read_text(encoding="utf-8"))
    document["scenario"]["duration_s"] = duration_s
    return parse_scenario(document, source=str(path))


def config(rate_hz: float) -> GatewayConfig:
    return GatewayConfig(
        loop=LoopSettings(rate_hz=rate_hz),
        observers=(ObserverEntry("ekf-pe", initial_speed_mps=0.1),),
        zenoh=ZenohSettings(enabled=False),
    )


def rig_alone_cpu() -> float:
    with can.Bus(interface="virtual", channel="bench-rig-alone") as bus:
        cpu, wall = time.process_time(), time.monotonic()
        RigEmulator(scenario(DURATION_S), bus).run(threading.Event())
        return (time.process_time() - cpu) / (time.monotonic() - wall)


def loop_figures(rate_hz: float) -> dict[str, float]:
    RecordingKeeper.lateness_s = []
    live_module.RateKeeper = RecordingKeeper  # type: ignore[misc]
    wheels = DATABASE.get_message_by_name("RigWheelSpeed12").frame_id
    speeds = DATABASE.get_message_by_name("GwSpeed12").frame_id
    seen: list[tuple[float, int]] = []
    channel = f"bench-{rate_hz:g}"
    with (
        can.Bus(interface="virtual", channel=channel) as gateway_bus,
        can.Bus(interface="virtual", channel=channel) as rig_bus,
        can.Bus(interface="virtual", channel=channel) as tap,
    ):
        notifier = can.Notifier(tap, [lambda m: seen.append((time.monotonic(), m.arbitration_id))])
        gateway = Gateway(config(rate_hz), gateway_bus)
        stop = threading.Event()
        runner = threading.Thread(target=lambda: gateway.run(stop))
        cpu, wall = time.process_time(), time.monotonic()
        runner.start()
        RigEmulator(scenario(DURATION_S), rig_bus).run(threading.Event())
        stop.set()
        runner.join()
        cpu_share = (time.process_time() - cpu) / (time.monotonic() - wall)
        notifier.stop()
    lateness = np.array(RecordingKeeper.lateness_s[10:]) * 1e6
    assert lateness.size, "the gateway's loop kept no RecordingKeeper's deadlines"
    latencies, last_in = [], None
    for at, frame_id in seen:
        if frame_id == wheels:
            last_in = at
        elif frame_id == speeds and last_in is not None:
            latencies.append((at - last_in) * 1e3)
    return {
        "p50_us": float(np.percentile(lateness, 50)),
        "p99_us": float(np.percentile(lateness, 99)),
        "overruns": float(gateway.counters.overruns),
        "ticks": float(gateway.counters.ticks),
        "cpu": cpu_share,
        "latency_p50_ms": float(np.percentile(latencies, 50)),
        "latency_p99_ms": float(np.percentile(latencies, 99)),
    }


def capacity(rate_fps: float, seconds: float = 2.0) -> tuple[float, float]:
    """``(frames/s sent, backlog drain time s)`` with frames paced at ``rate_fps``."""
    encoder = FrameEncoder(DATABASE)
    channel = f"bench-capacity-{rate_fps:g}"
    with (
        can.Bus(interface="virtual", channel=channel) as gateway_bus,
        can.Bus(interface="virtual", channel=channel) as feeder,
    ):
        gateway = Gateway(config(500.0), gateway_bus)
        stop = threading.Event()
        runner = threading.Thread(target=lambda: gateway.run(stop))
        runner.start()
        time.sleep(0.2)
        frames = [encoder.encode("RigWheelSpeed12", {"Wheel1Speed": 1.0, "Wheel2Speed": 1.0})
                  for _ in range(int(rate_fps * seconds))]  # fmt: skip
        started = time.monotonic()
        for k, (frame_id, data) in enumerate(frames):
            due = started + k / rate_fps
            while time.monotonic() < due:
                time.sleep(0)
            feeder.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
        sent_rate = len(frames) / (time.monotonic() - started)
        ended = time.monotonic()
        while gateway.counters.received < len(frames) and time.monotonic() - ended < 5.0:
            time.sleep(0.001)
        drain = time.monotonic() - ended
        stop.set()
        runner.join()
        assert gateway.counters.received == len(frames), "frames lost"
    return sent_rate, drain


def main() -> None:
    print(f"gateway loop, ekf-pe on paper 1's rig, {DURATION_S:.0f} s each, virtual bus in process")
    baseline = rig_alone_cpu()
    for rate in (500.0, 1000.0):
        f = loop_figures(rate)
        print(
            f"  {rate:6.0f} Hz: lateness p50 {f['p50_us']:6.0f} us, p99 {f['p99_us']:6.0f} us; "
            f"overruns {f['overruns']:.0f} of {f['ticks']:.0f} ticks; CPU {100 * f['cpu']:.0f} % "
            f"of a core ({f['cpu'] / baseline:.1f}x the rig alone, {100 * baseline:.0f} %); "
            f"newest wheel frame to the estimate frame p50 {f['latency_p50_ms']:.1f} ms, "
            f"p99 {f['latency_p99_ms']:.1f} ms"
        )
    print(f"  input capacity beside the 500 Hz loop (saturated bus ~{SATURATED_FPS:.0f} fps):")
    for rate in (2000.0, 4000.0, 7400.0, 12000.0):
        sent, drain = capacity(rate)
        verdict = "keeps up" if drain < 0.05 else f"backlog drained in {drain * 1e3:.0f} ms"
        print(
            f"    {sent:7.0f} frames/s ({sent / SATURATED_FPS:.2f}x saturated): {verdict}, "
            "none lost"
        )


if __name__ == "__main__":
    main()
