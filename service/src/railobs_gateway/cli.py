"""``railobs-gateway``: the daemon, its live monitor and its self-check.

    railobs-gateway [--config gateway.toml] [-i socketcan] [-c vcan0] [-b BITRATE] [--rate HZ]
                    [--time-scale X] [--duration S] [--log-json]
    railobs-gateway monitor [--key 'railobs/**'] [--connect tcp/127.0.0.1:7447] [--duration S]
                    [--mode peer|client] [--zenoh-config ZENOH.json5]
                    [--record FILE.jsonl] [--plot FILE.png]
    railobs-gateway self-check [--config gateway.toml]
    railobs-gateway replay LOG [--config gateway.toml] [--csv ESTIMATES.csv] [--mf4 EST.mf4]
    railobs-gateway health [--config gateway.toml]
    railobs-gateway check-mapping [--config gateway.toml] [--mapping MAPPING.toml]

Environment variables (``RAILOBS_INTERFACE``, ``RAILOBS_CHANNEL``,
``RAILOBS_BITRATE``, ``RAILOBS_RATE_HZ``, ``RAILOBS_TIME_SCALE``, ``RAILOBS_ZENOH_MODE``,
``RAILOBS_VEHICLE``, ``RAILOBS_UNIT``) sit between the file and the command
line. SIGINT or SIGTERM stops the gateway cleanly and prints its counters; a
second signal forces exit.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import socket
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import can
import numpy as np

from railobs.config import ConfigError, positive_seconds
from railobs.logcheck import checked_frames
from railobs.stopping import stop_on_signals
from railobs_gateway.config import GatewayConfig, StartError, load_config
from railobs_gateway.gateway import Gateway, bus_mapping, unit_of
from railobs_gateway.keys import info_key

EXIT_BAD_CONFIG = 2
SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)
log = logging.getLogger("railobs_gateway")


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        entry = {
            "time": self.formatTime(record),
            "level": record.levelname,
            "logger": record.name,
            "message": record.getMessage(),
        }
        entry.update(getattr(record, "fields", {}))
        return json.dumps(entry, default=str)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] == "monitor":
        from railobs_gateway import monitor

        return monitor.main(args[1:])
    if args and args[0] == "self-check":
        return _self_check(args[1:])
    if args and args[0] == "replay":
        return _replay(args[1:])
    if args and args[0] == "health":
        return _health(args[1:])
    if args and args[0] == "check-mapping":
        return _check_mapping(args[1:])
    return _run(args)


def _run_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="railobs-gateway", description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", type=Path, help="gateway.toml (defaults if absent)")
    parser.add_argument("-i", "--interface", help="python-can interface (socketcan, virtual, ...)")
    parser.add_argument("-c", "--channel", help="CAN channel (vcan0, ...)")
    parser.add_argument("-b", "--bitrate", type=int, help="bit/s (real interfaces only)")
    parser.add_argument("--rate", type=float, help="loop rate, Hz (100-2000)")
    parser.add_argument("--time-scale", type=float, help="plant s per wall s (a slowed rig)")
    parser.add_argument("--duration", type=positive_seconds, help="stop after this many seconds")
    parser.add_argument("--log-json", action="store_true", help="structured logs, one JSON a line")
    return parser


def configure(args: argparse.Namespace) -> GatewayConfig:
    return load_config(
        args.config,
        overrides={
            "bus.interface": args.interface,
            "bus.channel": args.channel,
            "bus.bitrate": args.bitrate,
            "loop.rate_hz": args.rate,
            "loop.time_scale": args.time_scale,
        },
    )


def open_bus(config: GatewayConfig, fd: bool = False) -> can.BusABC:
    """The configured bus; ``fd``: opened for CAN FD frames (the mapping reads some)."""
    options: dict[str, Any] = {"interface": config.bus.interface, "channel": config.bus.channel}
    if config.bus.bitrate is not None:
        options["bitrate"] = config.bus.bitrate
    if fd:
        options["fd"] = True
    bus = can.Bus(**options)
    _size_receive_buffer(bus, config.bus.receive_buffer_bytes)
    return bus


def _size_receive_buffer(bus: can.BusABC, size: int) -> None:
    """Room for bursts (python-can #657) on a bus read through a socket (SocketCAN, UDP
    multicast): ``SO_RCVBUF`` on a duplicate of its descriptor, which is the same socket."""
    try:
        raw = socket.socket(fileno=os.dup(bus.fileno()))
    except (NotImplementedError, OSError):
        return  # not a socket (the virtual bus): nothing the kernel could drop
    with raw:
        try:  # root may go past net.core.rmem_max, which caps SO_RCVBUF silently
            raw.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, size)
        except PermissionError:
            raw.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size)
        log.info(
            "railobs-gateway: receive buffer %d bytes",
            raw.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF),
        )


def _run(argv: list[str]) -> int:
    args = _run_parser().parse_args(argv)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JsonFormatter() if args.log_json else logging.Formatter("%(message)s"))
    logging.basicConfig(level=logging.INFO, handlers=[handler], force=True)
    try:
        config = configure(args)
        fd = bus_mapping(config).carries_fd
    except (ConfigError, OSError, ValueError) as error:  # ValueError: a DBC unreadable
        print(f"railobs-gateway: {error}", file=sys.stderr)
        return EXIT_BAD_CONFIG
    try:
        bus = open_bus(config, fd)
    except (can.CanError, OSError, ValueError) as error:
        print(
            f"railobs-gateway: cannot open {config.bus.interface} channel {config.bus.channel}: "
            f"{error}",
            file=sys.stderr,
        )
        return EXIT_BAD_CONFIG
    stop = threading.Event()
    stop_on_signals(stop, "railobs-gateway")
    if args.duration is not None:
        deadline = threading.Timer(args.duration, stop.set)
        deadline.daemon = True  # a signal before the deadline ends the process at once
        deadline.start()
    with bus:
        try:
            gateway = Gateway(config, bus)
        except (ConfigError, ValueError) as error:
            print(f"railobs-gateway: {error}", file=sys.stderr)
            return EXIT_BAD_CONFIG
        try:
            counters = run_with_zenoh(gateway, config, stop)
        except StartError as error:
            print(f"railobs-gateway: {error}", file=sys.stderr)
            return EXIT_BAD_CONFIG
    log.info(
        "railobs-gateway: stopped; %s",
        counters.summary(),
        extra={"fields": {"counters": counters.as_dict()}},
    )
    return 0


def run_with_zenoh(gateway: Gateway, config: GatewayConfig, stop: threading.Event) -> Any:
    """Run ``gateway`` with its Zenoh session (when enabled) around it."""
    observers = ", ".join(e.name for e in config.observers)
    log.info(
        "railobs-gateway: %s on %s %s, %s at %g Hz, Zenoh %s",
        config.plant.name,
        config.bus.interface,
        config.bus.channel,
        observers,
        config.loop.rate_hz,
        f"{config.zenoh.mode} {config.zenoh.base_key}" if config.zenoh.enabled else "off",
        extra={"fields": {"event": "start"}},
    )
    if not config.zenoh.enabled:
        return gateway.run(stop)
    from railobs_gateway.zenoh_link import ZenohLink

    with ZenohLink(config.zenoh, gateway.describe) as link:
        return gateway.run(stop, link.session)


def _self_check(argv: list[str]) -> int:
    """Build everything a start would (config, DBC, plant, observers, the Zenoh session) and
    run the loop for 0.2 s."""
    parser = argparse.ArgumentParser(prog="railobs-gateway self-check")
    parser.add_argument("--config", type=Path)
    args = parser.parse_args(argv)
    try:
        config = load_config(args.config)
        with can.Bus(interface="virtual", channel="railobs-self-check") as bus:
            gateway = Gateway(config, bus)
            stop = threading.Event()
            threading.Timer(0.2, stop.set).start()
            counters = run_with_zenoh(gateway, config, stop)
    except (ConfigError, ValueError, OSError, StartError) as error:
        print(f"railobs-gateway self-check: {error}", file=sys.stderr)
        return EXIT_BAD_CONFIG
    print(
        f"railobs-gateway self-check: ok ({config.plant.name}, {gateway.primary}, "
        f"{counters.ticks} ticks, {counters.can_published} frames out)"
    )
    return 0


def _check_mapping(argv: list[str]) -> int:
    """Check a mapping file against its DBC (the config's, or ``--mapping``) and print the
    resolved table and the bus load of each plant's cyclic frames."""
    parser = argparse.ArgumentParser(prog="railobs-gateway check-mapping")
    parser.add_argument("--config", type=Path)
    parser.add_argument("--mapping", type=Path, help="a mapping file (default: the config's)")
    args = parser.parse_args(argv)
    from railobs.canbus.busload import DEFAULT_BITRATE_BPS, LOAD_BUDGET
    from railobs.canbus.mapping import load_mapping, plant_bus_load, resolved_table

    try:
        config = load_config(args.config)
        path = args.mapping or (Path(config.bus.mapping) if config.bus.mapping else None)
        mapping = load_mapping(path)
    except (ConfigError, ValueError, OSError) as error:
        print(f"railobs-gateway check-mapping: {error}", file=sys.stderr)
        return EXIT_BAD_CONFIG
    print("\n".join(resolved_table(mapping)))
    bitrate = config.bus.bitrate or DEFAULT_BITRATE_BPS
    over = []
    for plant in mapping.plants:
        load = plant_bus_load(mapping, plant, bitrate)
        print(f"{plant}: bus load {100 * load:.1f} % of {bitrate / 1e6:g} Mbit/s "
              f"(budget {100 * LOAD_BUDGET:.0f} %)")  # fmt: skip
        if load > LOAD_BUDGET:
            over.append(plant)
    if over:
        print(f"railobs-gateway check-mapping: {', '.join(over)} over the bus-load budget",
              file=sys.stderr)  # fmt: skip
        return EXIT_BAD_CONFIG
    return 0


def _health(argv: list[str]) -> int:
    """Exit 0 if the gateway this config describes answers its Zenoh queryable (a health check)."""
    parser = argparse.ArgumentParser(prog="railobs-gateway health")
    parser.add_argument("--config", type=Path)
    parser.add_argument("--timeout", type=float, default=3.0)
    args = parser.parse_args(argv)
    import zenoh

    from railobs_gateway.zenoh_link import session_config, zenoh_reason

    try:
        config = load_config(args.config)
    except (ConfigError, OSError) as error:
        print(f"railobs-gateway health: {error}", file=sys.stderr)
        return EXIT_BAD_CONFIG
    endpoints = [*config.zenoh.listen, *config.zenoh.connect]
    key = info_key(config.zenoh.base_key)
    try:
        zenoh_config = session_config("client", [], endpoints, False, config.zenoh.config_file)
        # The gateway's access control is for the links it accepts; on this outbound client
        # it would refuse the check's own query.
        zenoh_config.insert_json5("access_control/enabled", "false")
        with zenoh.open(zenoh_config) as session:
            # The first answer will do: the query's end can take until the timeout.
            answers = (r.ok for r in session.get(key, timeout=args.timeout) if r.ok is not None)
            answer = next(answers, None)
    except zenoh.ZError as error:
        print(f"railobs-gateway health: {zenoh_reason(error)}", file=sys.stderr)
        return 1
    if answer is None:
        print(f"railobs-gateway health: no answer on {key}", file=sys.stderr)
        return 1
    status = json.loads(answer.payload.to_string())["status"]
    ticks, primary = status["counters"]["ticks"], status["primary"]
    print(f"railobs-gateway health: ok, {ticks} ticks, primary {primary}")
    return 0


def _replay(argv: list[str]) -> int:
    """Run the configured observers over a recorded log as fast as possible (``Gateway.replay``)."""
    parser = argparse.ArgumentParser(prog="railobs-gateway replay")
    parser.add_argument("log", type=Path, help="candump .log, .asc, .blf or .mf4")
    parser.add_argument("--config", type=Path)
    parser.add_argument("--csv", type=Path, help="write the primary observer's estimates")
    parser.add_argument(
        "--mf4", type=Path, help="write them as MDF4, with units, validity and sigma"
    )
    args = parser.parse_args(argv)
    kept: list[tuple[float, Any]] = []
    try:
        config = load_config(args.config)
        if not args.log.is_file():
            raise ValueError(f"{args.log}: no such log file")
        with can.Bus(interface="virtual", channel="railobs-replay") as bus:
            primary = config.observers[0].name

            def keep(t_s: float, name: str, estimate: Any) -> None:
                if name == primary:
                    kept.append((t_s, estimate))

            gateway = Gateway(config, bus, on_estimates=keep)
            counters = gateway.replay(checked_frames(lambda: can.LogReader(args.log), args.log))
        names = gateway.estimate_names(primary)
        if args.mf4 is not None:
            from railobs_gateway.mf4_estimates import write_estimates_mf4

            write_estimates_mf4(
                args.mf4, primary, names, [unit_of(n) for n in names],
                np.array([t for t, _ in kept]), np.array([e.values for _, e in kept]),
                np.array([e.valid for _, e in kept]), np.array([e.std for _, e in kept]),
            )  # fmt: skip
    except (ConfigError, ValueError, OSError, RuntimeError) as error:
        print(f"railobs-gateway replay: {error}", file=sys.stderr)
        return EXIT_BAD_CONFIG
    if args.csv is not None:
        rows = [",".join([f"{t:.6f}", *(f"{v:.9g}" for v in e.values)]) for t, e in kept]
        header = ",".join(["t_s", *names])
        args.csv.write_text("\n".join([header, *rows]) + "\n", encoding="utf-8")
    print(f"railobs-gateway replay: {args.log}: {counters.summary()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
