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
import sys
import threading
from pathlib import Path

from railobs.config import ConfigError, positive_seconds
from railobs.exit_status import EXIT_BAD_INPUT
from railobs.stopping import stop_on_signals
from railobs_gateway.bus import OPEN_ERRORS, cannot_open, open_bus
from railobs_gateway.config import GatewayConfig, load_config
from railobs_gateway.errors import StartError
from railobs_gateway.gateway import Gateway
from railobs_gateway.launch import run_with_zenoh
from railobs_gateway.parts import bus_mapping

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
    except OPEN_ERRORS as error:
        print(f"railobs-gateway: {cannot_open(config, error)}", file=sys.stderr)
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
