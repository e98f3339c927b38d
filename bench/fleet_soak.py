"""A fleet of gateways watched through two Zenoh routers, and the faults a fleet meets.

    python bench/fleet_soak.py [--gateways 4] [--outage-s 10] [--settle-s 20] [--cycles 1]
                                                                          (``make fleet-soak``)

As root (or where the kernel gives an unprivileged user namespaces) it re-runs itself in a
network and mount namespace of its own. There, the hub (this namespace: loopback only) holds
the two routers (``railobs-gateway router`` on ``docs/fleet/router-a.json5`` and
``router-b.json5``, B linked to A) and the monitor (``railobs-gateway monitor --ledger``, a
peer connected to both). Each gateway has a network namespace of its own with its rig on
its own ``udp_multicast`` bus (one group per namespace: python-can binds every group to one
port, so two in one namespace hear each other), linked to the hub by a veth pair. Each
gateway runs ``docs/fleet/gateway.toml`` as it ships, but for its addresses: a client of
both routers, its own first (odd gateways A's, even B's).

Each cycle injects, one after the other, ``--settle-s`` apart:

- ``router-a`` and ``router-b``: the router SIGKILLed, restarted ``--outage-s`` later;
- ``partition``: one gateway's link set down for ``--outage-s``, then up again;
- ``gateway``: one gateway SIGKILLed and started again at once.

Then the gateways stop (SIGTERM: each says what it put), then the monitor (its ledger: what
it received of each gateway, the gaps in each estimate's sequence numbers and when). The
last line printed is one JSON object (``docs/fleet.md`` reads it).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import zenoh
from soak import repeated_scenario  # bench/: run as a script

ROOT = Path(__file__).resolve().parents[1]
FLEET = ROOT / "docs" / "fleet"
BIN = Path(sys.executable).parent
INSIDE = "FLEET_SOAK_IN_NAMESPACE"
"""Set in the namespaces' run (not ``RAILOBS_*``: the gateway warns of a variable not its own)."""
GROUP = "239.74.163.2"
"""Each namespace's bus: python-can's default group, routed to its loopback."""
HUB_PORTS = {"a": 7447, "b": 7448}
"""The routers' ports in the hub (on separate hosts, both would be 7447)."""
RATE_HZ = 100.0
"""Each gateway's loop rate, and its rig's sensors' (paper 1's cycle samples its encoders and
torques at 500 Hz: four such rigs and their gateways overran 27 % of the gateways' ticks on
two cores); the JSON says the overruns."""
START_S = 180.0
"""How long the fleet may take to come up (a guard against a hang only)."""
SEEN_AGAIN_S = 30.0
"""How long after a fault's end every gateway must be seen again (its liveliness token at
the watcher and its samples at the monitor)."""
GRACE_S = 1.0
"""A gap whose receive times fall this close to a fault's window is the fault's."""


def namespace(index: int) -> str:
    return f"railobs-fleet-{index}"


def sh(*command: str) -> None:
    subprocess.run(command, check=True)


def build_network(gateways: int) -> None:
    """The hub's loopback, and each gateway's namespace: ``10.77.<i>.2`` over a veth pair to
    the hub's ``10.77.<i>.1``, with multicast on its own loopback."""
    sh("ip", "link", "set", "lo", "up")
    for i in range(1, gateways + 1):
        ns = namespace(i)
        sh("ip", "netns", "add", ns)
        sh("ip", "link", "add", f"fleet{i}", "type", "veth", "peer", "name", "uplink", "netns", ns)
        sh("ip", "addr", "add", f"10.77.{i}.1/24", "dev", f"fleet{i}")
        sh("ip", "link", "set", f"fleet{i}", "up")
        for command in (
            ["addr", "add", f"10.77.{i}.2/24", "dev", "uplink"],
            ["link", "set", "uplink", "up"],
            ["link", "set", "lo", "up"],
            ["link", "set", "lo", "multicast", "on"],
            ["route", "add", "224.0.0.0/4", "dev", "lo"],
        ):
            sh("ip", "-n", ns, *command)


def gateway_config(index: int, folder: Path) -> Path:
    """``docs/fleet/gateway.toml`` with this gateway's vehicle and routers, its own first."""
    text = (FLEET / "gateway.toml").read_text(encoding="utf-8")
    order = ("a", "b") if index % 2 else ("b", "a")
    routers = [f"tcp/10.77.{index}.1:{HUB_PORTS[r]}" for r in order]
    shipped = '["tcp/router-a.example:7447", "tcp/router-b.example:7447"]'
    assert shipped in text, "docs/fleet/gateway.toml's connect line changed"
    text = text.replace(shipped, json.dumps(routers)).replace("vehicle1", f"vehicle{index}")
    text = text.replace("[zenoh]", f"[loop]\nrate_hz = {RATE_HZ}\n\n[zenoh]")
    config = folder / f"gateway{index}.toml"
    config.write_text(text, encoding="utf-8")
    return config


def fleet_scenario(minutes: float, folder: Path) -> Path:
    """Paper 1's cycle repeated for ``minutes``, its sensors sampled at ``RATE_HZ``."""
    scenario = repeated_scenario(minutes, folder)
    text = scenario.read_text(encoding="utf-8")
    sampled = re.sub(r"(?m)^sample_rate_hz = .*$", f"sample_rate_hz = {RATE_HZ}", text)
    assert sampled.count(f"sample_rate_hz = {RATE_HZ}") == 4, "paper 1's sensors changed"
    scenario.write_text(sampled, encoding="utf-8")
    return scenario


class Fleet:
    """Every process of the soak, and starting and stopping them."""

    def __init__(self, gateways: int, folder: Path, scenario: Path) -> None:
        self.count, self.folder, self.scenario = gateways, folder, scenario
        self.routers: dict[str, subprocess.Popen[bytes]] = {}
        self.gateways: dict[int, subprocess.Popen[bytes]] = {}
        self.rigs: dict[int, subprocess.Popen[bytes]] = {}
        self.runs: dict[int, list[Path]] = {i: [] for i in range(1, gateways + 1)}
        """Each gateway's stderr files, one a start."""
        self.monitor: subprocess.Popen[bytes] | None = None
        self.ledger = folder / "ledger.json"

    def start_router(self, name: str) -> None:
        command = [str(BIN / "railobs-gateway"), "router", "--config",
                   str(FLEET / f"router-{name}.json5"), "--listen",
                   f"tcp/0.0.0.0:{HUB_PORTS[name]}"]  # fmt: skip
        if name == "b":
            command += ["--connect", f"tcp/127.0.0.1:{HUB_PORTS['a']}"]
        with (self.folder / f"router-{name}.log").open("ab") as log:
            self.routers[name] = subprocess.Popen(command, stderr=log)

    def start_monitor(self) -> None:
        command = [str(BIN / "railobs-gateway"), "monitor", "--mode", "peer", "--quiet",
                   "--recover", "--ledger", str(self.ledger)]  # fmt: skip
        for port in HUB_PORTS.values():
            command += ["--connect", f"tcp/127.0.0.1:{port}"]
        with (self.folder / "monitor.log").open("ab") as log:
            self.monitor = subprocess.Popen(command, stderr=log)

    def start_gateway(self, index: int) -> None:
        stderr = self.folder / f"gateway{index}-{len(self.runs[index])}.log"
        self.runs[index].append(stderr)
        command = ["ip", "netns", "exec", namespace(index), str(BIN / "railobs-gateway"),
                   "--config", str(gateway_config(index, self.folder)),
                   "-i", "udp_multicast", "-c", GROUP, "--log-json"]  # fmt: skip
        with stderr.open("wb") as log:
            self.gateways[index] = subprocess.Popen(command, stderr=log)

    def start_rig(self, index: int) -> None:
        command = ["ip", "netns", "exec", namespace(index), str(BIN / "railobs-sim"), "rig",
                   str(self.scenario), "-i", "udp_multicast", "-c", GROUP]  # fmt: skip
        with (self.folder / f"rig{index}.log").open("wb") as log:
            self.rigs[index] = subprocess.Popen(command, stderr=log)

    def stop_all(self) -> dict[str, Any]:
        """Gateways first (each says what it put), then the monitor (its ledger), the rest."""
        memory_end = rss_kib(self.monitor)
        cpu_s = self.cpu_seconds()
        for gateway in self.gateways.values():
            gateway.send_signal(signal.SIGTERM)
        exits = {i: gateway.wait(timeout=60) for i, gateway in self.gateways.items()}
        time.sleep(2.0)  # the last samples on their way to the monitor
        assert self.monitor is not None
        self.monitor.send_signal(signal.SIGTERM)
        monitor_exit = self.monitor.wait(timeout=60)
        for process in [*self.rigs.values(), *self.routers.values()]:
            process.send_signal(signal.SIGTERM)
            process.wait(timeout=60)
        return {"gateway_exits": exits, "monitor_exit": monitor_exit, "memory_end": memory_end,
                "cpu_s": cpu_s}  # fmt: skip

    def cpu_seconds(self) -> dict[str, dict[int, float]]:
        """Each running process's CPU time so far, by pid, in its group."""
        groups = {"gateways": self.gateways.values(), "rigs": self.rigs.values(),
                  "routers": self.routers.values(), "monitor": [self.monitor]}  # fmt: skip
        return {
            name: {p.pid: cpu_seconds(p) for p in processes if p is not None}
            for name, processes in groups.items()
        }

    def kill_everything(self) -> None:
        for process in [*self.gateways.values(), *self.rigs.values(), *self.routers.values(),
                        *([self.monitor] if self.monitor else [])]:  # fmt: skip
            if process.poll() is None:
                process.kill()
                process.wait()


def cpu_seconds(process: subprocess.Popen[bytes] | None) -> float:
    """A running process's CPU time so far (user and system), s, from ``/proc``."""
    if process is None or process.poll() is not None:
        return 0.0
    fields = Path(f"/proc/{process.pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def rss_kib(process: subprocess.Popen[bytes] | None) -> int | None:
    """A process's resident memory, KiB, from ``/proc``."""
    if process is None:
        return None
    for line in Path(f"/proc/{process.pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return None


class Watcher:
    """Which gateways' liveliness tokens are alive now, asked through both routers."""

    def __init__(self) -> None:
        config = zenoh.Config()
        config.insert_json5("mode", '"peer"')
        config.insert_json5("listen/endpoints", "[]")
        endpoints = [f"tcp/127.0.0.1:{port}" for port in HUB_PORTS.values()]
        config.insert_json5("connect/endpoints", json.dumps(endpoints))
        config.insert_json5("scouting/multicast/enabled", "false")
        self.session = zenoh.open(config)

    def alive(self) -> set[str]:
        replies = self.session.liveliness().get("railobs/**", timeout=1.0)
        return {str(r.ok.key_expr) for r in replies if r.ok is not None}

    def first_sample(self, base: str, timeout_s: float) -> float | None:
        """Seconds until a sample under ``base`` arrives, or None: a restarted gateway's token
        is up at its session's start, its first sample only once it has built its observers."""
        heard = threading.Event()
        subscriber = self.session.declare_subscriber(f"{base}/**", lambda _sample: heard.set())
        started = time.monotonic()
        try:
            return time.monotonic() - started if heard.wait(timeout_s) else None
        finally:
            subscriber.undeclare()

    def wait_for(self, bases: set[str], timeout_s: float, *, gone: bool = False) -> float | None:
        """Seconds until every one of ``bases`` is alive (``gone``: none is), or None."""
        started = time.monotonic()
        while time.monotonic() - started < timeout_s:
            alive = self.alive()
            if (not alive & bases) if gone else bases <= alive:
                return time.monotonic() - started
            time.sleep(0.1)
        return None


def base_of(index: int) -> str:
    return f"railobs/vehicle{index}/gear1"


def run_faults(
    fleet: Fleet, watcher: Watcher, outage_s: float, settle_s: float, cycles: int
) -> list[dict[str, Any]]:
    bases = {base_of(i) for i in range(1, fleet.count + 1)}
    faults: list[dict[str, Any]] = []
    for cycle in range(cycles):
        target = 1 + (cycle % fleet.count)
        for fault in ("router-a", "router-b", "partition", "gateway"):
            record: dict[str, Any] = {"fault": fault, "start_s": time.monotonic()}
            if fault.startswith("router-"):
                name = fault.removeprefix("router-")
                fleet.routers[name].kill()
                fleet.routers[name].wait()
                time.sleep(outage_s)
                fleet.start_router(name)
            elif fault == "partition":
                record["gateway"] = target
                sh("ip", "link", "set", f"fleet{target}", "down")
                time.sleep(outage_s)
                sh("ip", "link", "set", f"fleet{target}", "up")
            else:
                victim = 1 + ((target + 1) % fleet.count)
                record["gateway"] = victim
                fleet.gateways[victim].kill()
                fleet.gateways[victim].wait()
                # Its token must be seen gone first, or the old one would be taken for it back.
                record["gone_s"] = watcher.wait_for({base_of(victim)}, SEEN_AGAIN_S, gone=True)
                fleet.start_gateway(victim)
            record["end_s"] = time.monotonic()
            record["liveliness_s"] = watcher.wait_for(bases, SEEN_AGAIN_S)
            settled_from = record["end_s"]
            if fault == "gateway":  # the settle counts from its first sample, not its token
                record["first_sample_s"] = watcher.first_sample(
                    base_of(record["gateway"]), SEEN_AGAIN_S
                )
                settled_from = time.monotonic()
            faults.append(record)
            time.sleep(max(0.0, settle_s - (time.monotonic() - settled_from)))
    return faults


def exit_counters(log: Path) -> dict[str, Any] | None:
    """The counters a gateway gave at its exit (its last JSON line), or None (killed)."""
    lines = [line for line in log.read_text(errors="replace").splitlines() if line.startswith("{")]
    for line in reversed(lines):
        record = json.loads(line)
        if "counters" in record:
            return record["counters"]  # type: ignore[no-any-return]
    return None


def in_window(after_s: float, resumed_s: float, faults: list[dict[str, Any]]) -> dict | None:  # type: ignore[type-arg]
    """The fault whose window (from its start to every gateway seen again) holds a gap."""
    for fault in faults:
        until_s = fault["end_s"] + (fault["liveliness_s"] or SEEN_AGAIN_S) + GRACE_S
        if after_s <= until_s and resumed_s >= fault["start_s"] - GRACE_S:
            return fault
    return None


def account(
    fleet: Fleet, ledger: dict[str, Any], faults: list[dict[str, Any]], t0: float
) -> dict[str, Any]:
    """Per gateway what it put and the monitor received, the losses in and outside faults;
    per fault, when each gateway was heard again."""
    gateways: dict[str, Any] = {}
    lost_outside = 0
    for fault in faults:
        fault["lost"], fault["heard_again_s"] = {}, {}
    for i in range(1, fleet.count + 1):
        base = base_of(i)
        runs = sorted(ledger.get(base, {}).get("runs", {}).values(), key=lambda r: r["first_s"])
        counters = [exit_counters(log) for log in fleet.runs[i]]
        said_all = [c for c in counters if c is not None]
        put = sum(c["zenoh_published"] for c in said_all)
        killed = [r["published"] or 0 for r, c in zip(runs, counters, strict=False) if c is None]
        received = sum(r["received"] for r in runs)
        lost_in, lost_out, untimed = 0, 0, 0
        for run, said in zip(runs, counters, strict=False):
            gap_lost = 0
            for key, track in run["keys"].items():
                for missing, after_s, resumed_s in track["gaps"]:
                    gap_lost += missing
                    fault = in_window(after_s, resumed_s, faults)
                    if fault is None:
                        lost_out += missing
                    else:
                        lost_in += missing
                        fault["lost"][base] = fault["lost"].get(base, 0) + missing
                        if key.endswith("/status") and not missing:
                            continue  # a late status (2 Hz) is not a gateway unheard
                        heard = resumed_s - fault["end_s"]
                        fault["heard_again_s"][base] = max(
                            fault["heard_again_s"].get(base, 0.0), heard
                        )
            if said is not None:  # a clean exit: what it put and what arrived add up; the
                # status and every estimate carry sequence numbers, so nothing else is lost
                untimed += said["zenoh_published"] - run["received"] - gap_lost
        for run in runs[1:]:  # a restarted gateway is heard again with its new run
            for fault in faults:
                if fault["fault"] == "gateway" and fault.get("gateway") == i:
                    fault["heard_again_s"][base] = run["first_s"] - fault["end_s"]
        lost_outside += lost_out + max(untimed, 0)
        gateways[base] = {
            "router_first": "a" if i % 2 else "b",
            "put": put + sum(killed),
            "put_by_killed_runs_at_least": sum(killed),
            "received": received,
            "runs": len(runs),
            "lost_in_faults": lost_in,
            "lost_outside_faults": lost_out,
            "unaccounted": untimed,
            "dropped_before_zenoh": sum(c["zenoh_dropped"] for c in said_all),
            "overruns_pct": round(
                100.0
                * sum(c["overruns"] for c in said_all)
                / max(1, sum(c["ticks"] for c in said_all)),
                2,
            ),
        }
    return {
        "per_gateway": gateways,
        "faults": [
            {
                "fault": f["fault"],
                **({"gateway": base_of(f["gateway"])} if "gateway" in f else {}),
                "start_s": round(f["start_s"] - t0, 3),
                **({"gone_s": round(f["gone_s"], 3)} if f.get("gone_s") is not None else {}),
                "end_s": round(f["end_s"] - t0, 3),
                "liveliness_again_s": None
                if f["liveliness_s"] is None
                else round(f["liveliness_s"], 3),
                "heard_again_s": {k: round(max(v, 0.0), 3) for k, v in f["heard_again_s"].items()},
                "recovery_s": None
                if f["liveliness_s"] is None
                else round(max([f["liveliness_s"], *f["heard_again_s"].values()]), 3),
                "lost": f["lost"],
            }
            for f in faults
        ],
        "lost_outside_faults": lost_outside,
    }


def soak(gateways: int, outage_s: float, settle_s: float, cycles: int) -> dict[str, Any]:
    folder = Path(tempfile.mkdtemp(prefix="railobs-fleet-"))
    minutes = (START_S / 2 + cycles * 4 * (outage_s + settle_s)) / 60.0
    fleet = Fleet(gateways, folder, fleet_scenario(minutes, folder))
    build_network(gateways)
    try:
        fleet.start_router("a")
        fleet.start_router("b")
        fleet.start_monitor()
        watcher = Watcher()
        for i in range(1, gateways + 1):
            fleet.start_rig(i)
            fleet.start_gateway(i)
        up_s = watcher.wait_for({base_of(i) for i in range(1, gateways + 1)}, START_S)
        assert up_s is not None, f"the fleet did not come up in {START_S} s: see {folder}"
        time.sleep(settle_s)
        t0 = time.monotonic()
        memory_start = rss_kib(fleet.monitor)
        cpu_start_s = fleet.cpu_seconds()
        faults = run_faults(fleet, watcher, outage_s, settle_s, cycles)
        stopped = fleet.stop_all()
        wall_s = time.monotonic() - t0
        watcher.session.close()
    finally:
        fleet.kill_everything()
    ledger = json.loads(fleet.ledger.read_text(encoding="utf-8"))
    report = {
        "gateways": gateways,
        "rate_hz": RATE_HZ,
        "outage_s": outage_s,
        "seen_again_within_s": SEEN_AGAIN_S,
        "up_s": round(up_s, 3),
        **account(fleet, ledger, faults, t0),
        "monitor_memory_kib": {"start": memory_start, "end": stopped["memory_end"]},
        "cpu_cores": {  # each group's CPU time from the first fault to the end, over that
            # time (a process started since: all of its own)
            name: round(
                sum(s - cpu_start_s[name].get(pid, 0.0) for pid, s in used.items()) / wall_s, 3
            )
            for name, used in stopped["cpu_s"].items()
        },
        "exits": {"gateways": stopped["gateway_exits"], "monitor": stopped["monitor_exit"]},
        "logs": str(folder),
    }
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gateways", type=int, default=4)
    parser.add_argument("--outage-s", type=float, default=10.0)
    parser.add_argument("--settle-s", type=float, default=20.0)
    parser.add_argument("--cycles", type=int, default=1)
    args = parser.parse_args()
    if os.environ.get(INSIDE) != "1":
        unshare = shutil.which("unshare")
        if unshare is None or shutil.which("ip") is None:
            raise SystemExit("fleet soak: needs unshare(1) and ip(8) (util-linux, iproute2)")
        prefix = [unshare, "--net", "--mount"]
        if os.geteuid() != 0:
            prefix.append("--map-root-user")
        environment = {**os.environ, INSIDE: "1"}
        sys.exit(subprocess.run([*prefix, sys.executable, *sys.argv], env=environment).returncode)
    sh("mount", "--make-rprivate", "/")
    sh("mount", "-t", "tmpfs", "none", "/run")  # the namespaces' names: this soak's alone
    report = soak(args.gateways, args.outage_s, args.settle_s, args.cycles)
    print(json.dumps(report))


if __name__ == "__main__":
    main()
