"""The gateway's loop against a bare loop on the same deadlines, with the rig in another process,
and the causal latency from each wheel frame's arrival to the estimate computed from it.

Separate processes on this host, python-can's ``udp_multicast`` on loopback between the rig and
the gateway (the VM's vcan is emulated, too slow for timing: ``tests/system`` checks the same
processes there for correctness):

- **bare loop** (the baseline): the gateway's ``RateKeeper`` on the same deadlines, beside the
  same rig, in a process of its own with nothing to do;
- **gateway**: ekf-pe on paper 1's rig (``railobs-sim rig`` in its own process), with a receive
  thread or receiving in its loop (the default), under load also at ``SCHED_FIFO``; the
  loop's lateness and overruns, each tick's work (µs, the loop's own cost per tick) and its
  share of the period (the tick budget);
- **causal latency**: from each wheel frame's arrival in the gateway's socket (the kernel's
  receive stamp) to the end of the first tick whose observers began after the receiver took it,
  the tick whose estimate it is in (``CLOCK_MONOTONIC``): receiving in the loop, a frame waits
  in the socket for the next tick, and that wait counts;
- **several observers**: ekf-pe and ekf-mu in one gateway at 1 kHz; then the three plants at
  once, a rig and a gateway each, every gateway with all of its plant's observers at its own
  rate, each beside a bare loop of its own.

Each pair runs idle and then beside a CPU hog on every core (the host's load stated); the
figures that matter are the gateway's against the bare loop's in the same conditions, as
ratios. ``bench/gateway_ingest.py`` floods the gateway with twice a saturated bus.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import contextlib
import json
import multiprocessing
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, cast

import numpy as np

SECONDS = 8.0
WARM_UP_TICKS = 50
GROUP = "239.74.163.{}"
FIFO_PRIORITY = 50
TUNED = Path(__file__).resolve().parents[1] / "docs" / "tuned"
KINDS = {
    "thread": "receive thread",
    "loop": "receiving in the loop",
    "fifo": "receiving in the loop, SCHED_FIFO",
    "process": "a receiver process",
}
WHEEL_FRAME = "RigWheelSpeed12"
"""Slot 1 of it is a wheel's speed on each plant."""
PORT = 43113
"""python-can's ``udp_multicast`` port. Its sockets bind to it on every address, so each group
sharing a port reaches every socket on it: runs at once take a port each."""
PLANTS = (
    ("paper1-case1", ("ekf-pe", "ekf-mu"), 1000.0),
    ("paper2-dry-120", ("disturbance-kf", "pe-pi"), 500.0),
    ("paper3-case1", ("mass-ekf", "robust-lmi"), 500.0),
)
"""The three plants at once: a scenario, its paper's observer and ours, the loop's rate."""


@dataclass(frozen=True)
class Run:
    """One loop in a process of its own."""

    kind: str
    """``bare`` (the baseline) or a gateway: ``thread``, ``loop``, ``fifo`` (:data:`KINDS`)."""
    rate_hz: float
    group: str
    scenario: str = "paper1-case1"
    observers: tuple[str, ...] = ("ekf-pe",)
    port: int = PORT


def bus_environment(port: int) -> dict[str, str]:
    """The environment in which python-can opens ``udp_multicast`` on ``port``."""
    return {**os.environ, "CAN_CONFIG": json.dumps({"port": port})}


def lateness_figures(lateness_s: list[float], overruns: int, ticks: int) -> dict[str, float]:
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
    cpu_s = time.process_time()
    while keeper.tick * keeper.period_s < seconds:
        keeper.wait()
        lateness.append(keeper.last_lateness_s)
    figures = lateness_figures(lateness, keeper.overruns, keeper.tick)
    return {**figures, "cpu_share": (time.process_time() - cpu_s) / seconds}


def gateway_config(run: Run) -> Any:
    """The gateway's config for ``run``: its plant, its observers (each with its tuned file
    where ``docs/tuned`` has one, and the scenario's beliefs), no Zenoh."""
    from railobs_gateway.config import (
        BusSettings,
        GatewayConfig,
        LoopSettings,
        ObserverEntry,
        PlantSettings,
        Receiving,
    )
    from railobs_gateway.zenoh_settings import ZenohSettings
    from railobs_sim.scenario import load_scenario

    scenario = load_scenario(run.scenario)
    entries = []
    for name in run.observers:
        tuned = TUNED / f"{name}.toml"
        entries.append(
            ObserverEntry(
                name,
                tuning=str(tuned) if tuned.exists() else None,
                initial_speed_mps=scenario.observer_initial_speed_mps(),
                initial_mu0=scenario.observer_initial_mu0(),
            )
        )
    receiver = {"thread": Receiving.THREAD, "process": Receiving.PROCESS}.get(run.kind)
    return GatewayConfig(
        bus=BusSettings(interface="udp_multicast", channel=run.group),
        plant=PlantSettings(name=scenario.plant.name),
        loop=LoopSettings(rate_hz=run.rate_hz, receiver=receiver or Receiving.LOOP),
        observers=tuple(entries),
        zenoh=ZenohSettings(enabled=False),
    )


@contextmanager
def stamped_gateway(wheel_frame: str) -> Iterator[dict[str, Any]]:
    """The gateway's classes stamping, while inside (``CLOCK_MONOTONIC``): each tick's
    lateness; when each tick woke, began its observers' work and ended; when each
    ``wheel_frame`` reached the socket (the kernel's receive stamp) and when the receiver took
    it."""
    import can

    import railobs_gateway.live as live_module
    from railobs.canbus.database import load_database
    from railobs_gateway.core import GatewayCore, TickOutput
    from railobs_gateway.ratekeeper import RateKeeper
    from railobs_gateway.receiver import Receiver
    from railobs_gateway.receiver_process import SharedStore

    wheel_id = load_database().get_message_by_name(wheel_frame).frame_id
    stamps: dict[str, Any] = {
        "lateness": [], "woke": [], "arrivals": [], "ticks": [], "last_arrival": None,
    }  # fmt: skip

    class StampingKeeper(RateKeeper):
        def wait(self, *how: Any) -> float:
            """The rate keeper's wait, as the loop asks it (its idle and spin), stamped."""
            deadline = super().wait(*how)
            stamps["woke"].append(time.monotonic())
            stamps["lateness"].append(self.last_lateness_s)
            return deadline

    handle, step = Receiver.handle, GatewayCore.step

    def stamped_handle(self: Receiver, message: can.Message, arrival_s: float) -> None:
        if message.arbitration_id == wheel_id:
            taken = time.monotonic()
            in_socket_s = max(time.time() - message.timestamp, 0.0)
            stamps["arrivals"].append((taken - in_socket_s, taken))
        handle(self, message, arrival_s)

    def stamped_step(self: GatewayCore, tick: int, now: float) -> TickOutput:
        started = time.monotonic()
        out = step(self, tick, now)
        stamps["ticks"].append((stamps["woke"][-1], started, time.monotonic()))
        if isinstance(self.store, SharedStore):  # a receiver process: its arrival stamps
            arrived_s = wheel_arrival(self)
            if arrived_s != stamps["last_arrival"]:
                stamps["arrivals"].append((arrived_s, started))
                stamps["last_arrival"] = arrived_s
        return out

    def wheel_arrival(core: GatewayCore) -> float:
        """When the wheel frame this tick used arrived (the receiver process's stamp)."""
        parts = core.parts
        channel = next(c for (f, _), c in parts.channel_map.inputs.items() if f == wheel_frame)
        store = cast(SharedStore, core.store)
        _, ages = store.snapshot(0.0)
        return float(-ages[parts.store.channels.index(channel)])

    keeper = live_module.RateKeeper
    live_module.RateKeeper = StampingKeeper  # type: ignore[misc]
    Receiver.handle = stamped_handle  # type: ignore[method-assign]
    GatewayCore.step = stamped_step  # type: ignore[method-assign]
    try:
        yield stamps
    finally:
        live_module.RateKeeper = keeper  # type: ignore[misc]
        Receiver.handle = handle  # type: ignore[method-assign]
        GatewayCore.step = step  # type: ignore[method-assign]


def tick_figures(stamps: dict[str, Any], rate_hz: float) -> dict[str, float]:
    """From ``stamps``: each tick's work from its wake-up to its end (µs: receiving in the
    loop, the observers, the frames; p50, p99, max, and p99 as a share of the period) and
    each wheel frame's causal latency (ms), from its arrival in the socket to the end of the
    first tick whose observers began after the receiver took it (frames that arrived after
    the warm-up's ticks)."""
    ticks = np.array(stamps["ticks"])
    woke, starts, ends = ticks[:, 0], ticks[:, 1], ticks[:, 2]
    work = (ends - woke)[WARM_UP_TICKS:] * 1e6
    arrivals = np.array(stamps["arrivals"])
    used_by = np.searchsorted(starts, arrivals[:, 1], side="left")
    # Frames that came while the gateway was still building wait in its socket for the first
    # tick: a start-up backlog, not the loop's latency.
    inside = (used_by < len(ticks)) & (arrivals[:, 0] >= woke[WARM_UP_TICKS])
    latency = (ends[used_by[inside]] - arrivals[inside, 0]) * 1e3
    return {
        "work_p50_us": float(np.percentile(work, 50)),
        "work_p99_us": float(np.percentile(work, 99)),
        "work_max_us": float(work.max()),
        "budget_p99": float(np.percentile(work, 99) * 1e-6 * rate_hz),
        "latency_p50_ms": float(np.percentile(latency, 50)),
        "latency_p99_ms": float(np.percentile(latency, 99)),
        "latency_max_ms": float(latency.max()),
        "wheel_frames": float(len(arrivals)),
    }


def gateway_loop(run: Run, seconds: float) -> dict[str, float]:
    """The gateway on ``run.group``: its loop, its ticks' work and the causal latency
    stamped; ``fifo``: at ``SCHED_FIFO`` priority :data:`FIFO_PRIORITY` (``[realtime]
    priority``)."""
    import can

    from railobs_gateway import realtime
    from railobs_gateway.config import RealtimeSettings
    from railobs_gateway.gateway import Gateway

    config = gateway_config(run)
    with (
        stamped_gateway(WHEEL_FRAME) as stamps,
        can.Bus(interface="udp_multicast", channel=run.group) as bus,  # the rig's default port
    ):
        gateway = Gateway(config, bus)
        stop = threading.Event()
        threading.Timer(seconds, stop.set).start()
        realtime.apply(RealtimeSettings(priority=FIFO_PRIORITY if run.kind == "fifo" else 0))
        cpu_s = time.process_time()
        gateway.run(stop)
        cpu_s = time.process_time() - cpu_s
    figures = lateness_figures(
        stamps["lateness"], gateway.counters.overruns, gateway.counters.ticks
    )
    figures.update(
        tick_figures(stamps, run.rate_hz),
        received=float(gateway.counters.received),
        cpu_share=cpu_s / seconds,
    )
    return figures


def start_child(run: Run, out: Path) -> subprocess.Popen[bytes]:
    """``run`` in a fresh interpreter (its own GIL), writing its figures to ``out`` as JSON."""
    command = [sys.executable, __file__, json.dumps(asdict(run)), str(out)]
    return subprocess.Popen(command, env=bus_environment(run.port))


def children(runs: Sequence[Run]) -> list[dict[str, float]]:
    """Every run at once, each in a process of its own; their figures, in order."""
    with tempfile.TemporaryDirectory() as folder:
        outs = [Path(folder) / f"{k}.json" for k in range(len(runs))]
        started = [start_child(run, out) for run, out in zip(runs, outs, strict=True)]
        for child in started:
            if child.wait() != 0:
                raise RuntimeError(f"a benchmark child failed: {child.args}")
        return [json.loads(out.read_text()) for out in outs]


def start_rig(scenario: str, group: str, port: int = PORT) -> subprocess.Popen[bytes]:
    rig = Path(sys.executable).parent / "railobs-sim"
    return subprocess.Popen(
        [str(rig), "rig", scenario, "-i", "udp_multicast", "-c", group],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=bus_environment(port),
    )  # fmt: skip


@contextmanager
def rigs(placed: Sequence[tuple[str, str, int]]) -> Iterator[None]:
    """A rig process for each ``(scenario, group, port)`` while inside."""
    started = [start_rig(*where) for where in placed]
    try:
        yield
    finally:
        for rig in started:
            rig.terminate()
            rig.wait(timeout=30)


def fifo_allowed() -> bool:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
    except PermissionError:
        return False
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return True


def _hog() -> None:
    while True:
        pass


@contextmanager
def hogs(count: int) -> Iterator[None]:
    """``count`` busy loops at normal priority while inside."""
    started = [multiprocessing.Process(target=_hog, daemon=True) for _ in range(count)]
    for hog in started:
        hog.start()
    try:
        yield
    finally:
        for hog in started:
            hog.kill()


def measure(rate_hz: float, group: str, kinds: Sequence[str]) -> dict[str, dict[str, float]]:
    """The bare loop and each gateway ``kinds``, one after the other, each beside a rig of
    its own."""
    figures = {}
    for kind in ("bare", *kinds):
        with rigs([("paper1-case1", group, PORT)]):
            (figures[kind],) = children([Run(kind, rate_hz, group)])
    return figures


def describe_gateway(gw: dict[str, float], bare: dict[str, float], rate_hz: float) -> str:
    period_ms = 1e3 / rate_hz
    return (
        f"lateness p99 {gw['p99_us']:.0f} us ({gw['p99_us'] / max(bare['p99_us'], 1.0):.2f}x "
        f"the bare loop's; max {gw['max_us']:.0f}), overruns {gw['overruns']:.0f} of "
        f"{gw['ticks']:.0f} ({100 * gw['overruns'] / gw['ticks']:.2f} %, bare "
        f"{100 * bare['overruns'] / bare['ticks']:.2f} %); tick work p50 "
        f"{gw['work_p50_us']:.0f} us, p99 {gw['work_p99_us']:.0f} ({100 * gw['budget_p99']:.0f}"
        f" % of the period), max {gw['work_max_us']:.0f}; wheel frame to the end of the tick "
        f"that used it p50 {gw['latency_p50_ms']:.2f} ms, p99 {gw['latency_p99_ms']:.2f} ms "
        f"({gw['latency_p99_ms'] / (period_ms + 0.5):.2f}x a period + 0.5 ms), max "
        f"{gw['latency_max_ms']:.2f} ms"
    )


def describe_bare(bare: dict[str, float]) -> str:
    return (
        f"lateness p99 {bare['p99_us']:.0f} us (max {bare['max_us']:.0f}), overruns "
        f"{bare['overruns']:.0f} of {bare['ticks']:.0f}"
    )


def _report(rate_hz: float, load: str, figures: dict[str, dict[str, float]]) -> None:
    bare = figures["bare"]
    print(f"  {rate_hz:5.0f} Hz, {load}: bare loop beside the rig: {describe_bare(bare)}")
    for kind, gw in figures.items():
        if kind != "bare":
            print(f"    gateway, {KINDS[kind]}: {describe_gateway(gw, bare, rate_hz)}")


def several_observers(group: str) -> None:
    """ekf-pe and ekf-mu in one gateway at 1 kHz beside paper 1's rig, against a bare loop."""
    rate = 1000.0
    figures = {}
    for run in (Run("bare", rate, group), Run("loop", rate, group, observers=PLANTS[0][1][:2])):
        with rigs([("paper1-case1", group, PORT)]):
            (figures[run.kind],) = children([run])
    print(f"  ekf-pe and ekf-mu at once, {rate:.0f} Hz, idle host: bare loop beside the rig: "
          f"{describe_bare(figures['bare'])}")  # fmt: skip
    print(f"    gateway: {describe_gateway(figures['loop'], figures['bare'], rate)}")


def three_plants(group_base: int) -> dict[str, dict[str, Any]]:
    """Each plant with its observers at its own rate beside its rig, first alone (each beside
    a bare loop of its own), then the three at once: three rigs and three gateways, and then
    three bare loops beside the same three rigs. Returns each plant's figures at once."""
    gateways = [
        Run("loop", rate, GROUP.format(group_base + k), scenario, observers, PORT + 1 + k)
        for k, (scenario, observers, rate) in enumerate(PLANTS)
    ]
    placed = [(run.scenario, run.group, run.port) for run in gateways]
    print("  each plant alone, beside its rig:")
    for run, where in zip(gateways, placed, strict=True):
        figures = []
        for kind in ("bare", "loop"):
            with rigs([where]):
                figures += children([replace(run, kind=kind)])
        _report_plant(run, figures[1], figures[0])
    print("  the three plants at once, three rigs and three gateways on the host:")
    with rigs(placed):
        gateway_figures = children(gateways)
    with rigs(placed):
        bare_figures = children([replace(run, kind="bare") for run in gateways])
    at_once = {}
    for run, gw, bare in zip(gateways, gateway_figures, bare_figures, strict=True):
        _report_plant(run, gw, bare)
        at_once[run.scenario] = {
            "observers": list(run.observers),
            "rate_hz": run.rate_hz,
            "overruns_pct": 100 * gw["overruns"] / gw["ticks"],
            "bare_overruns_pct": 100 * bare["overruns"] / bare["ticks"],
            "tick_work_p50_us": gw["work_p50_us"],
            "tick_work_p99_us": gw["work_p99_us"],
        }
    return at_once


def _report_plant(run: Run, gw: dict[str, float], bare: dict[str, float]) -> None:
    where = f"{run.scenario} at {run.rate_hz:.0f} Hz, {', '.join(run.observers)}"
    print(f"    {where}: {describe_gateway(gw, bare, run.rate_hz)}")
    print(f"      its bare loop: {describe_bare(bare)}")


TARGET_PAIRS = 5
"""How many times the target's pair (the default gateway and the bare loop, 1 kHz, idle) runs:
one bare loop's p99 moves 110-630 us from run to run on this host, so one ratio says little."""


def target_pairs(group: str) -> dict[str, Any]:
    """The headline figures: ekf-pe at 1 kHz receiving in the loop on an idle host, against
    the bare loop, :data:`TARGET_PAIRS` pairs one after the other; each pair's ratios and
    their median (returned)."""
    rate = 1000.0
    pairs: dict[str, list[float]] = {
        "lateness_ratio": [], "overruns_pct": [], "latency_p99_ms": [], "tick_work_p50_us": [],
        "tick_work_p99_us": [], "bare_overruns_pct": [],
    }  # fmt: skip
    for _ in range(TARGET_PAIRS):
        figures = measure(rate, group, ("loop",))
        bare, gw = figures["bare"], figures["loop"]
        pairs["lateness_ratio"].append(gw["p99_us"] / max(bare["p99_us"], 1.0))
        pairs["overruns_pct"].append(100 * gw["overruns"] / gw["ticks"])
        pairs["bare_overruns_pct"].append(100 * bare["overruns"] / bare["ticks"])
        pairs["latency_p99_ms"].append(gw["latency_p99_ms"])
        pairs["tick_work_p50_us"].append(gw["work_p50_us"])
        pairs["tick_work_p99_us"].append(gw["work_p99_us"])
        print(f"    bare p99 {bare['p99_us']:.0f} us; gateway {describe_gateway(gw, bare, rate)}")
    medians = {f"{name}_median": float(np.median(v)) for name, v in pairs.items()}
    ranges = {f"{name}_range": [min(v), max(v)] for name, v in pairs.items()}
    ratios, overruns, latencies = (
        pairs["lateness_ratio"],
        pairs["overruns_pct"],
        pairs["latency_p99_ms"],
    )
    work50, work99 = pairs["tick_work_p50_us"], pairs["tick_work_p99_us"]
    print(
        f"  over {TARGET_PAIRS} pairs: lateness p99 ratio median {np.median(ratios):.2f} (range "
        f"{min(ratios):.2f}-{max(ratios):.2f}; target <= 1.5), overruns median "
        f"{np.median(overruns):.2f} % (worst {max(overruns):.2f}; target < 0.5 %), latency p99 "
        f"median {np.median(latencies):.2f} ms (worst {max(latencies):.2f}; target <= 1.5 ms), "
        f"tick work p50 median {np.median(work50):.0f} us (target <= 100), p99 median "
        f"{np.median(work99):.0f} us (target <= 250)"
    )
    return {**medians, **ranges, "pairs": TARGET_PAIRS}


def four_axle(group_base: int) -> None:
    """axles-ekf on the four-axle vehicle's rig (paper 3's braking case on four axles) at
    500 Hz and 1 kHz, each against a bare loop beside the same rig."""
    scenario = "four-axle-case2"
    where = [(scenario, GROUP.format(group_base), PORT)]
    for rate in (500.0, 1000.0):
        figures = {}
        for kind in ("bare", "loop"):
            with rigs(where):
                run = Run(kind, rate, where[0][1], scenario, ("axles-ekf",))
                (figures[kind],) = children([run])
        print(f"  axles-ekf, {rate:.0f} Hz, idle host: bare loop beside the rig: "
              f"{describe_bare(figures['bare'])}")  # fmt: skip
        print(f"    gateway: {describe_gateway(figures['loop'], figures['bare'], rate)}")


SECTIONS = ("target", "ekf-pe", "observers", "plants", "four-axle")
"""What ``main`` measures (the command line may name some): the target pairs; ekf-pe
alone at 500 Hz and 1 kHz, idle and loaded, with a receive thread too; several observers in
one gateway; the three plants alone and at once; axles-ekf beside the four-axle rig."""


def main(sections: Sequence[str]) -> dict[str, Any]:
    """Measure ``sections``, print the figures for people; return the sections' figures a
    machine reads (``--json``): ``target`` and ``plants`` so far."""
    cores = os.cpu_count() or 1
    figures: dict[str, Any] = {"cores": cores, "seconds_each": SECONDS}
    print(
        f"gateway and rig as separate processes over udp_multicast on loopback, "
        f"{SECONDS:.0f} s each, {cores} cores; the baseline is a bare loop on the same deadlines "
        "beside the same rig"
    )
    if "target" in sections:
        print(f" the default gateway (ekf-pe, receiving in its loop) at 1 kHz, idle host, "
              f"{TARGET_PAIRS} pairs:")  # fmt: skip
        figures["target"] = target_pairs(GROUP.format(5))
    if "ekf-pe" in sections:
        fifo = ("fifo",) if fifo_allowed() else ()
        if not fifo:
            print("  (SCHED_FIFO is not allowed here: its figures are left out)")
        print(" ekf-pe on paper 1's rig:")
        for k, rate in enumerate((500.0, 1000.0)):
            _report(rate, "idle host", measure(rate, GROUP.format(10 + k), ("thread", "loop")))
            with hogs(cores):
                loaded = measure(rate, GROUP.format(20 + k), ("thread", "loop", *fifo))
            _report(rate, f"{cores} CPU hogs", loaded)
    if "observers" in sections:
        print(" several observers:")
        several_observers(GROUP.format(30))
    if "plants" in sections:
        print(" the three plants:")
        figures["plants"] = three_plants(40)
    if "four-axle" in sections:
        print(" the four-axle vehicle:")
        four_axle(50)
    return figures


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1].startswith("{"):
        spec, out = sys.argv[1:]
        run = Run(**{**json.loads(spec), "observers": tuple(json.loads(spec)["observers"])})
        figures = (
            bare_loop(run.rate_hz, SECONDS) if run.kind == "bare" else gateway_loop(run, SECONDS)
        )
        Path(out).write_text(json.dumps(figures))
    else:
        arguments = sys.argv[1:]
        as_json = "--json" in arguments
        named = [a for a in arguments if a != "--json"]
        unknown = set(named) - set(SECTIONS)
        if unknown:
            sys.exit(
                f"usage: {sys.argv[0]} [--json] [{' '.join(SECTIONS)}]: not {', '.join(unknown)}"
            )
        if as_json:  # the text for people on stderr, one JSON object on stdout
            with contextlib.redirect_stdout(sys.stderr):
                result = main(named or SECTIONS)
            print(json.dumps(result))
        else:
            main(named or SECTIONS)
