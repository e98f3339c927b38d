"""``railobs-gateway monitor``: a live terminal view of one gateway or a fleet, over Zenoh.

It subscribes to ``<key>`` (a key expression: ``railobs/**`` for every
gateway, ``railobs/rig/gear1/**`` for one) and shows, per gateway, its
status (primary observer, health, stale inputs, loop overruns and lateness,
frame counters) and each observer's latest speeds, friction coefficients and
creep forces. ``--record`` writes every sample it saw as JSON lines;
``--plot`` draws the estimates it saw.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import zenoh

from railobs.stopping import stop_on_signals
from railobs_gateway.zenoh_link import session_config

REFRESH_S = 0.5


class Seen:
    """Everything received, by key; the latest payload per key for the view."""

    def __init__(self) -> None:
        self.samples: list[tuple[float, str, dict[str, Any]]] = []
        self.latest: dict[str, dict[str, Any]] = {}
        self.lock = threading.Lock()

    def take(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            payload = json.loads(sample.payload.to_string())
        except (ValueError, UnicodeDecodeError):
            return
        with self.lock:
            self.samples.append((time.monotonic(), key, payload))
            self.latest[key] = payload


def _number(value: Any, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def render(latest: dict[str, dict[str, Any]]) -> str:
    lines = []
    bases = sorted({key.rsplit("/status", 1)[0] for key in latest if key.endswith("/status")} |
                   {key.split("/est/")[0] for key in latest if "/est/" in key})  # fmt: skip
    if not bases:
        return "waiting for a gateway ..."
    for base in bases:
        status = latest.get(f"{base}/status", {})
        counters = status.get("counters", {})
        loop = status.get("loop", {})
        stale = ",".join(status.get("stale_inputs", [])) or "none"
        rejected = sum(counters.get("rejected", {}).values())
        lateness = _number(loop.get("last_lateness_us"), 0)
        lines.append(
            f"{base}  primary {status.get('primary', '?')}  stale {stale}  "
            f"overruns {loop.get('overruns', '-')}  lateness {lateness} us  "
            f"rx {counters.get('received', '-')} rejected {rejected} "
            f"tx CAN {counters.get('can_published', '-')} "
            f"Zenoh {counters.get('zenoh_published', '-')}"
        )
        for key in sorted(k for k in latest if k.startswith(f"{base}/est/")):
            payload = latest[key]
            values = payload.get("values", {})
            speeds = [f"{n.removeprefix('omega_').removesuffix('_radps')} {_number(v, 2)}"
                      for n, v in values.items() if n.endswith("_radps")]  # fmt: skip
            mu = [_number(v) for n, v in values.items() if n.startswith("mu_")]
            forces = [_number(v, 1) for n, v in values.items() if n.startswith("creep_force_")]
            speed = _number(values.get("reference_speed_mps"))
            lines.append(
                f"  {payload.get('observer', key)} t {_number(payload.get('t_s'), 2)} s  "
                f"health {payload.get('health')}  v {speed} m/s"
            )
            lines.append(f"    speeds rad/s: {'  '.join(speeds)}")
            if mu:
                lines.append(f"    mu: {'  '.join(mu)}    creep force N: {'  '.join(forces)}")
            elif forces:
                lines.append(f"    creep force N: {'  '.join(forces)}")
    return "\n".join(lines)


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="railobs-gateway monitor", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--key", default="railobs/**", help="key expression of the gateways")
    parser.add_argument("--connect", action="append", help="Zenoh endpoint (repeatable)")
    parser.add_argument("--mode", default="peer", choices=("peer", "client"))
    parser.add_argument("--duration", type=float, help="stop after this many seconds")
    parser.add_argument("--record", type=Path, help="write every sample seen (JSON lines)")
    parser.add_argument("--plot", type=Path, help="draw the estimates seen (.png)")
    parser.add_argument("--quiet", action="store_true", help="no live view")
    args = parser.parse_args(argv)
    connect = args.connect or ["tcp/127.0.0.1:7447"]
    stop = threading.Event()
    stop_on_signals(stop, "railobs-gateway monitor")
    seen = Seen()
    interactive = sys.stdout.isatty()
    with zenoh.open(session_config(args.mode, [], connect, False)) as session:
        subscriber = session.declare_subscriber(args.key, seen.take)
        started = time.monotonic()
        while not stop.wait(REFRESH_S if interactive else 1.0):
            if args.duration is not None and time.monotonic() - started >= args.duration:
                break
            if not args.quiet:
                with seen.lock:
                    view = render(dict(seen.latest))
                print(("\x1b[H\x1b[2J" if interactive else "") + view, flush=True)
        subscriber.undeclare()
    print(f"monitor: {len(seen.samples)} samples from {len({k for _, k, _ in seen.samples})} keys",
          file=sys.stderr)  # fmt: skip
    if args.record is not None:
        with args.record.open("w", encoding="utf-8") as out:
            for t, key, payload in seen.samples:
                out.write(json.dumps({"received_s": t, "key": key, "payload": payload}) + "\n")
    if args.plot is not None:
        plot(seen.samples, args.plot)
    return 0


def plot(samples: list[tuple[float, str, dict[str, Any]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series: dict[str, dict[str, list[tuple[float, float]]]] = {}
    for _, key, payload in samples:
        if "/est/" not in key:
            continue
        for name, value in payload.get("values", {}).items():
            if value is not None:
                series.setdefault(key, {}).setdefault(name, []).append((payload["t_s"], value))
    panels = (
        ("speeds, rad/s", "_radps"),
        ("friction coefficient", "mu_"),
        ("creep force, N", "creep_force_"),
    )
    figure, axes = plt.subplots(len(panels), 1, figsize=(10, 8), sharex=True)
    for axis, (title, pattern) in zip(axes, panels, strict=True):
        for key, by_name in series.items():
            for name, points in by_name.items():
                if pattern in name:
                    t, v = zip(*points, strict=True)
                    axis.plot(t, v, label=f"{key.split('/est/')[1]} {name}", linewidth=0.8)
        axis.set_ylabel(title)
        if axis.lines:
            axis.legend(fontsize=6, loc="center left", bbox_to_anchor=(1.0, 0.5))
    axes[-1].set_xlabel("gateway time, s")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
