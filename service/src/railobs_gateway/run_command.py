"""Run the gateway daemon: CAN in, observers at a fixed rate, estimates out on CAN and Zenoh.

    railobs-gateway [run] [--config gateway.toml] [-i socketcan] [-c vcan0] [-b BITRATE]
                    [--rate HZ] [--time-scale X] [--duration S] [--log-json]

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
from pathlib import Path
from typing import Any

import can

from railobs.config import ConfigError, positive_seconds
from railobs.exit_status import EXIT_BAD_INPUT
from railobs.stopping import stop_on_signals
from railobs_gateway import realtime
from railobs_gateway.config import GatewayConfig, load_config
from railobs_gateway.errors import StartError
from railobs_gateway.gateway import Gateway
from railobs_gateway.parts import bus_mapping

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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, help="gateway.toml (defaults if absent)")
    parser.add_argument("-i", "--interface", help="python-can interface (socketcan, virtual, ...)")
    parser.add_argument("-c", "--channel", help="CAN channel (vcan0, ...)")
    parser.add_argument("-b", "--bitrate", type=int, help="bit/s (real interfaces only)")
    parser.add_argument("--rate", type=float, help="loop rate, Hz (100-2000)")
    parser.add_argument("--time-scale", type=float, help="plant s per wall s (a slowed rig)")
    parser.add_argument("--duration", type=positive_seconds, help="stop after this many seconds")
    parser.add_argument("--log-json", action="store_true", help="structured logs, one JSON a line")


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


def run(args: argparse.Namespace) -> int:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JsonFormatter() if args.log_json else logging.Formatter("%(message)s"))
    logging.basicConfig(level=logging.INFO, handlers=[handler], force=True)
    try:
        config = configure(args)
        mapping = bus_mapping(config)
    except (ConfigError, OSError, ValueError) as error:  # ValueError: a DBC unreadable
        print(f"railobs-gateway: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        bus = open_bus(config, mapping.carries_fd)
    except (can.CanError, OSError, ValueError) as error:
        print(
            f"railobs-gateway: cannot open {config.bus.interface} channel {config.bus.channel}: "
            f"{error}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    stop = threading.Event()
    stop_on_signals(stop, "railobs-gateway")
    if args.duration is not None:
        deadline = threading.Timer(args.duration, stop.set)
        deadline.daemon = True  # a signal before the deadline ends the process at once
        deadline.start()
    with bus:
        try:
            gateway = Gateway(config, bus, mapping=mapping)
        except (ConfigError, ValueError) as error:
            print(f"railobs-gateway: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT
        try:
            counters = run_with_zenoh(gateway, config, stop)
        except StartError as error:
            print(f"railobs-gateway: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT
    log.info(
        "railobs-gateway: stopped; %s",
        counters.summary(),
        extra={"fields": {"counters": counters.as_dict()}},
    )
    return 0


def run_with_zenoh(gateway: Gateway, config: GatewayConfig, stop: threading.Event) -> Any:
    """Run ``gateway`` with its Zenoh session (when enabled) around it; the real-time
    settings apply from the loop's start (its threads, not Zenoh's)."""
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
        _apply_realtime(config)
        return gateway.run(stop)
    from railobs_gateway.zenoh_link import ZenohLink

    with ZenohLink(config.zenoh, gateway.describe) as link:
        _apply_realtime(config)
        return gateway.run(stop, link.session)


def _apply_realtime(config: GatewayConfig) -> None:
    applied = realtime.apply(config.realtime)
    if applied:
        log.info("railobs-gateway: real-time: %s", ", ".join(applied))
