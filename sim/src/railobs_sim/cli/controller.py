"""Run a scenario's traction and brake control on the gateway's estimate frames, in real time.

    railobs-sim controller SCENARIO [-i socketcan] [-c vcan0] [--mapping M.toml] [--speed 1.0]

It reads the gateway's vehicle and axle speed estimates with their valid flags, runs the
scenario's demands through its slip and slide control on them, and sends the ``Ctrl*``
command frames a rig run with ``--closed-loop`` obeys
(:mod:`railobs_sim.brake_controller`). It stops at the scenario's end, on SIGINT or
SIGTERM, or once the gateway has sent nothing for 2 s, and prints what it received and
sent.
"""

from __future__ import annotations

import argparse
import sys
import threading

import can

from railobs.canbus.mapping import load_mapping
from railobs.exit_status import EXIT_BAD_INPUT
from railobs.stopping import stop_on_signals
from railobs_sim.brake_controller import BrakeController
from railobs_sim.cli.rig import add_bus_arguments, open_bus
from railobs_sim.scenario import load_scenario


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario file, or the name of a shipped scenario")
    add_bus_arguments(parser)
    parser.add_argument("--speed", type=float, default=1.0, help="the rig's simulated s per wall s")


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if scenario.settings.command.readhesion is None:
        print(
            f"railobs-sim controller: {scenario.name} has no [command.readhesion]: "
            "nothing would act on the estimates",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    if not args.speed > 0:
        print(f"railobs-sim controller: --speed must be above 0, not {args.speed}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        mapping = None if args.mapping is None else load_mapping(args.mapping)
        bus = open_bus(args)
    except (can.CanError, OSError, ValueError) as error:
        print(f"railobs-sim controller: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    stop = threading.Event()
    stop_on_signals(stop, "railobs-sim controller")
    with bus:
        controller = BrakeController(scenario, bus, mapping=mapping, speed=args.speed)
        print(
            f"controller: {scenario.name} on {args.interface} {args.channel}",
            file=sys.stderr,
            flush=True,
        )
        report = controller.run(stop.is_set)
    print(report.summary(), file=sys.stderr)
    return 0
