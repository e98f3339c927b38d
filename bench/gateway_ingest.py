"""Twice a saturated 1 Mbit/s bus into the gateway's 1 kHz loop from another process, every
frame accounted for; and what each received frame costs the gateway, against python-can's own
receive and cantools' decode measured in the same run.

- **The flood:** paper 1's rig frames, recorded once offline (every frame valid, its counter in
  order), played by a process of its own at twice :data:`~railobs.canbus.busload.SATURATED_FPS`
  over python-can's ``udp_multicast`` on loopback. Played that fast, the rig's ~2,900 frames a
  second of plant time arrive ~5x faster than its plant moves: the estimates are not scored
  here, only what became of each frame and how the loop kept time.
- **Receivers**, one after the other, each beside a flood of its own:
  - python-can and cantools (the baseline): ``bus.recv`` and ``Database.decode_message`` for
    every frame, their CPU time (the thread's) per frame;
  - a bare loop on the gateway's 1 kHz deadlines (the timing baseline);
  - the gateway, receiving in its 1 kHz loop, ekf-pe: its counters against what was sent and
    what the socket dropped (``/proc/net/udp``'s count for the gateway's socket), the CPU time
    its receiving took per frame (drain: socket, checks, store), the loop's lateness and
    overruns against the bare loop's.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import contextlib
import functools
import json
import multiprocessing
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gateway_processes import (
    GROUP,
    Run,
    bare_loop,
    bus_environment,
    describe_bare,
    describe_gateway,
    gateway_config,
    lateness_figures,
    stamped_gateway,
    tick_figures,
)

from railobs.canbus.busload import SATURATED_FPS

FLOOD_FPS = 2.0 * SATURATED_FPS
RATE_HZ = 1000.0
SCENARIO = "paper1-case1"
LEAD_S = 4.0
"""How long before the flood a receiver starts (a gateway builds its observers first, and a
receiver process imports and opens its socket)."""
TAIL_S = 0.5
"""How long after the flood a receiver goes on (what the socket still holds)."""
CHANNEL = GROUP.format(50)
PORT = 43163
Frame = tuple[int, bytes, bool, bool]
"""``(id, data, extended, FD)``"""


def recorded_frames() -> list[Frame]:
    """Every frame paper 1's rig emulator sends over its scenario, as fast as it can."""
    import can

    from railobs_sim.rig import RigEmulator
    from railobs_sim.scenario import load_scenario

    frames: list[Frame] = []

    class Recorder(can.Listener):
        def on_message_received(self, msg: can.Message) -> None:
            frames.append((msg.arbitration_id, bytes(msg.data), msg.is_extended_id, msg.is_fd))

    with can.Bus(interface="virtual", channel="gateway-ingest") as bus:
        RigEmulator(load_scenario(SCENARIO), bus, speed=1e6, listener=Recorder()).run(
            threading.Event()
        )
    return frames


def socket_drops(bus: Any) -> int:
    """What the kernel dropped for want of room in ``bus``'s UDP socket (``/proc/net/udp``)."""
    inode = os.fstat(bus.fileno()).st_ino
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        if int(fields[9]) == inode:
            return int(fields[-1])
    raise RuntimeError("the bus's socket is not in /proc/net/udp")


def open_bus() -> Any:
    import can

    return can.Bus(interface="udp_multicast", channel=CHANNEL, port=PORT)


def play(frames: list[Frame], start_s: float, results: Any) -> None:
    """Send ``frames`` at :data:`FLOOD_FPS` from ``start_s`` (monotonic), in bursts of what is
    due; put how many went and the flood's wall time in ``results``."""
    import can

    messages = [
        can.Message(arbitration_id=i, data=d, is_extended_id=x, is_fd=fd, bitrate_switch=fd)
        for i, d, x, fd in frames
    ]
    sent = failed = 0
    with open_bus() as bus:
        while time.monotonic() < start_s:
            time.sleep(0.001)
        while sent + failed < len(messages):
            due = min(int((time.monotonic() - start_s) * FLOOD_FPS) + 1, len(messages))
            while sent + failed < due:
                try:
                    bus.send(messages[sent + failed])
                    sent += 1
                except can.CanError:
                    failed += 1
            time.sleep(0.0002)
        results.put({"sent": sent, "failed": failed, "wall_s": time.monotonic() - start_s})


def python_can_receiver(until_s: float, results: Any) -> None:
    """The baseline: python-can's receive and cantools' decode of every frame."""
    from railobs.canbus.database import load_database

    database = load_database()
    frames, cpu_s = 0, 0.0
    with open_bus() as bus:
        while time.monotonic() < until_s:
            started = time.thread_time()
            message = bus.recv(timeout=0.05)
            if message is not None:
                database.decode_message(message.arbitration_id, message.data)
                frames += 1
            cpu_s += time.thread_time() - started
        results.put({"received": frames, "cpu_s": cpu_s, "dropped": socket_drops(bus)})


def bare_receiver(until_s: float, results: Any) -> None:
    results.put(bare_loop(RATE_HZ, until_s - time.monotonic()))


def gateway_receiver(until_s: float, results: Any, kind: str = "loop") -> None:
    """The gateway at 1 kHz with ekf-pe, receiving in its loop (its drain's CPU time kept) or
    in a receiver process (``kind``: ``process``; its receiving is the child's CPU, not
    timed here)."""
    from railobs_gateway.gateway import Gateway
    from railobs_gateway.receiver import Receiver

    config = gateway_config(Run(kind, RATE_HZ, CHANNEL, port=PORT))
    os.environ.update(bus_environment(PORT))  # where a receiver process opens the bus
    drained = {"frames": 0, "cpu_s": 0.0}
    drain = Receiver.drain

    def timed_drain(self: Receiver, most: int) -> int:
        started = time.thread_time()
        taken = drain(self, most)
        drained["cpu_s"] += time.thread_time() - started
        drained["frames"] += taken
        return taken

    Receiver.drain = timed_drain  # type: ignore[method-assign]
    with stamped_gateway("RigWheelSpeed12") as stamps, open_bus() as bus:
        gateway = Gateway(config, bus)
        stop = threading.Event()
        threading.Timer(until_s - time.monotonic(), stop.set).start()
        counters = gateway.run(stop)
        dropped = socket_drops(bus)
    figures: dict[str, Any] = lateness_figures(
        stamps["lateness"], counters.overruns, counters.ticks
    )
    figures.update(tick_figures(stamps, RATE_HZ))
    figures.update(
        received=counters.received,
        used=counters.used,
        ignored=counters.ignored,
        rejected=dict(counters.rejected),
        added_up=counters.received_add_up(),
        dropped=dropped,
        drained=drained["frames"],
        cpu_s=drained["cpu_s"],
    )
    results.put(figures)


def beside_a_flood(
    frames: list[Frame], receiver: Callable[[float, Any], None]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """``receiver``'s figures and the player's, the two in processes of their own (fresh
    interpreters)."""
    context = multiprocessing.get_context("spawn")
    results: Any = context.Queue()
    played: Any = context.Queue()
    start_s = time.monotonic() + LEAD_S
    until_s = start_s + len(frames) / FLOOD_FPS + TAIL_S
    receiving = context.Process(target=receiver, args=(until_s, results))
    playing = context.Process(target=play, args=(frames, start_s, played))
    receiving.start()
    playing.start()
    flood, figures = played.get(timeout=600), results.get(timeout=600)
    playing.join()
    receiving.join()
    return figures, flood


def main() -> dict[str, Any]:
    """The flood's figures, printed for people; returned for ``--json``: the receiver
    process's at the top (the figures a flood is judged by), receiving in the loop beside."""
    frames = recorded_frames()
    seconds = len(frames) / FLOOD_FPS
    print(
        f"gateway ingest: {len(frames)} frames of paper 1's rig played at {FLOOD_FPS:,.0f} "
        f"frames/s (2x a saturated 1 Mbit/s bus) for {seconds:.1f} s from another process, "
        f"udp_multicast on loopback, {os.cpu_count()} cores, idle host otherwise"
    )
    base, flood = beside_a_flood(frames, python_can_receiver)
    base_us = 1e6 * base["cpu_s"] / max(base["received"], 1)
    print(
        f"  python-can recv + cantools decode (baseline): {base['received']} of {flood['sent']}"
        f" sent received, {base['dropped']} dropped by the socket; {base_us:.1f} us CPU a frame"
    )
    bare, _ = beside_a_flood(frames, bare_receiver)
    print(f"  bare loop at {RATE_HZ:.0f} Hz beside the flood: {describe_bare(bare)}")
    gw, flood = beside_a_flood(frames, gateway_receiver)
    flood_in_loop = flood
    lost = flood["sent"] - gw["received"]  # every frame received is the flood's
    gw_us = 1e6 * gw["cpu_s"] / max(gw["drained"], 1)
    print(
        f"  gateway, ekf-pe at {RATE_HZ:.0f} Hz receiving in its loop: {accounted(gw, flood)}, "
        f"{lost} lost, within the {gw['dropped']} the socket dropped (the gateway's own frames, "
        "which multicast echoes back, among them)"
    )
    print(
        f"    receiving (socket, checks, store): {gw_us:.1f} us CPU a frame, "
        f"{gw_us / base_us:.2f}x python-can + cantools'"
    )
    print(f"    loop: {describe_gateway(gw, bare, RATE_HZ)}")
    child, flood = beside_a_flood(frames, functools.partial(gateway_receiver, kind="process"))
    print(
        f"  gateway, ekf-pe at {RATE_HZ:.0f} Hz, a receiver process: {accounted(child, flood)}, "
        f"{flood['sent'] - child['received']} lost"
    )
    print(f"    loop: {describe_gateway(child, bare, RATE_HZ)}")
    return {
        "frames_per_s": FLOOD_FPS,
        "rate_hz": RATE_HZ,
        **flood_figures(child, flood, "process"),
        "bare_overruns_pct": 100 * bare["overruns"] / bare["ticks"],
        "in_loop": flood_figures(gw, flood_in_loop, "loop"),
    }


def flood_figures(gw: dict[str, Any], flood: dict[str, Any], receiver: str) -> dict[str, Any]:
    return {
        "receiver": receiver,
        "overruns_pct": 100 * gw["overruns"] / gw["ticks"],
        "frames_sent": flood["sent"],
        "frames_accounted": gw["received"] if gw["added_up"] else None,
        "frames_lost": flood["sent"] - gw["received"],
        "tick_work_p50_us": gw["work_p50_us"],
        "tick_work_p99_us": gw["work_p99_us"],
    }


def accounted(gw: dict[str, Any], flood: dict[str, Any]) -> str:
    return (
        f"{flood['sent']} sent ({flood['sent'] / flood['wall_s']:,.0f} frames/s achieved), "
        f"{gw['received']} received (used {gw['used']}, ignored {gw['ignored']}, rejected "
        f"{gw['rejected'] or 0}; adds up: {gw['added_up']})"
    )


if __name__ == "__main__":
    if sys.argv[1:] not in ([], ["--json"]):
        sys.exit(f"usage: {sys.argv[0]} [--json]")
    if sys.argv[1:] == ["--json"]:  # the text for people on stderr, one JSON object on stdout
        with contextlib.redirect_stdout(sys.stderr):
            result = main()
        print(json.dumps(result))
    else:
        main()
