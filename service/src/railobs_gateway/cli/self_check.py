"""Build everything a start would and run the loop for 0.2 s: a check of the config.

    railobs-gateway self-check [--config gateway.toml]

The config, the DBC and mapping, the plant, the observers and the Zenoh session are built as a
start would build them, on a virtual bus; any mistake is named, exit status 2.
"""

from __future__ import annotations

import argparse
import sys
import threading
from pathlib import Path

import can

from railobs.config import ConfigError
from railobs.exit_status import EXIT_BAD_INPUT
from railobs_gateway.config import load_config
from railobs_gateway.errors import StartError
from railobs_gateway.gateway import Gateway
from railobs_gateway.launch import run_with_zenoh


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path)


def run(args: argparse.Namespace) -> int:
    try:
        config = load_config(args.config)
        with can.Bus(interface="virtual", channel="railobs-self-check") as bus:
            gateway = Gateway(config, bus)
            stop = threading.Event()
            threading.Timer(0.2, stop.set).start()
            counters = run_with_zenoh(gateway, config, stop)
    except (ConfigError, ValueError, OSError, StartError) as error:
        print(f"railobs-gateway self-check: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(
        f"railobs-gateway self-check: ok ({config.plant.name}, {gateway.primary}, "
        f"{counters.ticks} ticks, {counters.can_published} frames out)"
    )
    return 0
