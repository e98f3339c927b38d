"""A long run of the default gateway beside the rig and the terminal monitor, each a process
of its own: the loop's overruns and the CAN frames dropped as too late over the whole run,
the rig's lateness beside them.

    python bench/soak.py [--minutes 10] [--json]        (``make soak``)

Paper 1's cycle (18 s: accelerate, coast, brake to standstill) repeated for ``--minutes``,
``railobs-sim rig`` on python-can's ``udp_multicast`` on loopback, ``railobs-gateway run``
with its defaults (ekf-mu at 500 Hz, Zenoh as a peer) and ``railobs-gateway monitor``
watching it. The baseline, measured in the same run: a bare loop on the gateway's deadlines
beside the same rig, for a tenth of the time.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path
from typing import Any

from gateway_processes import bare_loop, bus_environment

from railobs_sim.scenario import resolve

CYCLE = "paper1-case1"
GROUP = "239.74.163.60"
PORT = 43170
RATE_HZ = 500.0
"""The default gateway's rate."""
START_S = 8.0
"""How long the gateway and the monitor have to start before the rig does."""
BIN = Path(sys.executable).parent
REPEATED = (("track", "time_s", "mu0"), ("command", "time_s", "motor_torque_nm"))
"""The scenario's tables of time series the cycle repeats."""


def repeated_scenario(minutes: float, folder: Path) -> Path:
    """Paper 1's case 1 repeated for ``minutes``: each time series laid end to end, one cycle
    after the other, in a scenario file of its own."""
    text = resolve(CYCLE).read_text(encoding="utf-8")
    document = tomllib.loads(text)
    cycle_s = float(document["scenario"]["duration_s"])
    cycles = math.ceil(60.0 * minutes / cycle_s)
    for table, times, values in REPEATED:
        t, v = document[table][times], document[table][values]
        laid_t = [k * cycle_s + x for k in range(cycles) for x in t]
        laid_v = [x for _ in range(cycles) for x in v]
        block = text[text.index(f"[{table}]") :]
        start = text.index(f"[{table}]")
        block = re.sub(rf"(?m)^{times} = \[.*?\]$", f"{times} = {laid_t}", block, count=1)
        block = re.sub(rf"(?m)^{values} = \[.*?\]$", f"{values} = {laid_v}", block, count=1)
        text = text[:start] + block
    text = re.sub(r"(?m)^duration_s = .*$", f"duration_s = {cycles * cycle_s}", text, count=1)
    path = folder / f"{CYCLE}-x{cycles}.toml"
    path.write_text(text, encoding="utf-8")
    laid = tomllib.loads(text)
    assert laid["scenario"]["duration_s"] == cycles * cycle_s
    assert len(laid["command"]["time_s"]) == cycles * len(document["command"]["time_s"])
    return path


def soak(minutes: float) -> dict[str, Any]:
    environment = bus_environment(PORT)
    with tempfile.TemporaryDirectory() as folder:
        scenario = repeated_scenario(minutes, Path(folder))
        seconds = 60.0 * minutes
        gateway = subprocess.Popen(
            [str(BIN / "railobs-gateway"), "run", "-i", "udp_multicast", "-c", GROUP,
             "--log-json"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=environment,
        )  # fmt: skip
        monitor = subprocess.Popen(
            [str(BIN / "railobs-gateway"), "monitor", "--duration", str(seconds + 2 * START_S)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=environment,
        )  # fmt: skip
        time.sleep(START_S)
        rig = subprocess.run(
            [str(BIN / "railobs-sim"), "rig", str(scenario), "-i", "udp_multicast", "-c", GROUP],
            capture_output=True, text=True, env=environment, check=True,
        )  # fmt: skip
        gateway.send_signal(signal.SIGTERM)
        _, log = gateway.communicate(timeout=60)
        monitor.wait(timeout=2 * START_S + 60)
    lines = [json.loads(line) for line in log.splitlines() if line.startswith("{")]
    counters = next(line["counters"] for line in reversed(lines) if "counters" in line)
    late = re.search(r"late (\d+) \(max ([\d.]+) ms\)", rig.stderr)
    if gateway.returncode != 0 or late is None:
        raise RuntimeError(f"the soak's processes failed:\n{log[-2000:]}\n{rig.stderr[-2000:]}")
    return {
        "minutes": minutes,
        "ticks": counters["ticks"],
        "overruns": counters["overruns"],
        "overruns_pct": 100 * counters["overruns"] / max(counters["ticks"], 1),
        "can_late": counters["can_late"],
        "can_published": counters["can_published"],
        "received": counters["received"],
        "used": counters["used"],
        "rig_late": int(late.group(1)),
        "rig_max_lateness_ms": float(late.group(2)),
        "monitor_exit": monitor.returncode,
    }


def baseline(minutes: float) -> dict[str, Any]:
    """A bare loop at the gateway's rate beside the same rig, for a tenth of the soak."""
    environment = bus_environment(PORT)
    with tempfile.TemporaryDirectory() as folder:
        scenario = repeated_scenario(minutes / 10.0, Path(folder))
        rig = subprocess.Popen(
            [str(BIN / "railobs-sim"), "rig", str(scenario), "-i", "udp_multicast", "-c", GROUP],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=environment,
        )  # fmt: skip
        try:
            figures = bare_loop(RATE_HZ, 6.0 * minutes)
        finally:
            rig.terminate()
            rig.wait(timeout=30)
    return {"overruns_pct": 100 * figures["overruns"] / figures["ticks"], **figures}


def main(minutes: float) -> dict[str, Any]:
    print(
        f"soak: the default gateway (ekf-mu at {RATE_HZ:.0f} Hz, Zenoh peer), paper 1's rig "
        f"repeated for {minutes:g} min and the terminal monitor, each a process, udp_multicast "
        f"on loopback, {os.cpu_count()} cores"
    )
    bare = baseline(minutes)
    print(
        f"  bare loop beside the rig ({0.1 * minutes:g} min, the baseline): overruns "
        f"{bare['overruns']:.0f} of {bare['ticks']:.0f} ({bare['overruns_pct']:.2f} %)"
    )
    figures = soak(minutes)
    print(
        f"  gateway: overruns {figures['overruns']} of {figures['ticks']} "
        f"({figures['overruns_pct']:.2f} %, target < 0.5 %; bare {bare['overruns_pct']:.2f} %), "
        f"CAN frames dropped as too late {figures['can_late']} of "
        f"{figures['can_published'] + figures['can_late']} (target 0); frames received "
        f"{figures['received']}, used {figures['used']}"
    )
    print(
        f"  rig: late {figures['rig_late']} times (max {figures['rig_max_lateness_ms']:.1f} ms); "
        f"monitor exit {figures['monitor_exit']}"
    )
    return {**figures, "bare_overruns_pct": bare["overruns_pct"]}


if __name__ == "__main__":
    arguments = sys.argv[1:]
    as_json = "--json" in arguments
    arguments = [a for a in arguments if a != "--json"]
    minutes = 10.0
    if arguments[:1] == ["--minutes"] and len(arguments) == 2:
        minutes = float(arguments[1])
    elif arguments:
        sys.exit(f"usage: {sys.argv[0]} [--minutes M] [--json]")
    if as_json:  # the text for people on stderr, one JSON object on stdout
        with contextlib.redirect_stdout(sys.stderr):
            result = main(minutes)
        print(json.dumps(result))
    else:
        main(minutes)
