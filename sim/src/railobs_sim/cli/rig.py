"""Emulate the rig on a CAN bus, in real time.

    railobs-sim rig SCENARIO [-i socketcan] [-c vcan0] [-b BITRATE] [--speed 1.0]
                    [--closed-loop] [--record FILE.log|.asc|.blf|.mf4]

Runs the scenario's plant in real time and sends every sensor frame of
``dbc/railobs.dbc`` at its cycle time; ``--closed-loop`` takes the plant's
inputs from the controllers' command frames instead of the scenario.
``--record`` writes what the rig sends (and the commands it takes) with
python-can's writer for the file's suffix; the timestamps are the sample
instants. SIGINT or SIGTERM stops it cleanly; it prints what it sent.
"""

from __future__ import annotations

import argparse
import sys
import threading
from pathlib import Path
from typing import Any

import can

from railobs.canbus.database import load_database
from railobs.canbus.mapping import load_mapping
from railobs.stopping import stop_on_signals
from railobs_sim.observer_settings import observer_settings
from railobs_sim.rig import RigEmulator
from railobs_sim.scenario import Scenario, load_scenario

DEFAULT_INTERFACE = "socketcan" if sys.platform.startswith("linux") else "virtual"
DEFAULT_CHANNEL = "vcan0"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario file, or the name of a shipped scenario")
    add_bus_arguments(parser)
    parser.add_argument("--speed", type=float, default=1.0, help="simulated s per wall s")
    parser.add_argument(
        "--closed-loop", action="store_true", help="take the inputs from command frames"
    )
    parser.add_argument(
        "--record", type=Path, help="log what the rig sends (.log, .asc, .blf, .mf4)"
    )


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """python-can's conventions: ``-i/--interface``, ``-c/--channel``, ``-b/--bitrate``."""
    parser.add_argument(
        "--mapping", type=Path, help="a mapping file: the frames to send (default: the rig's)"
    )
    parser.add_argument("-i", "--interface", default=DEFAULT_INTERFACE)
    parser.add_argument("-c", "--channel", default=DEFAULT_CHANNEL)
    parser.add_argument("-b", "--bitrate", type=int, help="bit/s (real interfaces only)")


def open_bus(args: argparse.Namespace, fd: bool = False) -> can.BusABC:
    """The bus the arguments name; ``fd``: opened for CAN FD frames (the mapping has some)."""
    options: dict[str, Any] = {"interface": args.interface, "channel": args.channel}
    if args.bitrate is not None:
        options["bitrate"] = args.bitrate
    if fd:
        options["fd"] = True
    return can.Bus(**options)


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if not args.speed > 0:
        print(f"railobs-sim rig: --speed must be above 0, not {args.speed}", file=sys.stderr)
        return 2
    try:
        mapping = None if args.mapping is None else load_mapping(args.mapping)
    except ValueError as error:  # a ConfigError, or a DBC that cannot be read
        print(f"railobs-sim rig: {error}", file=sys.stderr)
        return 2
    if mapping is None:
        _warn_about_rates(scenario)
    try:
        bus = open_bus(args, fd=mapping is not None and mapping.carries_fd)
    except (can.CanError, OSError, ValueError) as error:
        print(
            f"railobs-sim rig: cannot open {args.interface} channel {args.channel}: {error}",
            file=sys.stderr,
        )
        return 2
    stop = threading.Event()
    stop_on_signals(stop, "railobs-sim rig")
    with bus:
        try:
            logger = None if args.record is None else can.Logger(args.record)
        except (NotImplementedError, ValueError, OSError) as error:  # .mf4 needs asammdf
            print(f"railobs-sim rig: cannot record to {args.record}: {error}", file=sys.stderr)
            return 2
        try:
            emulator = RigEmulator(
                scenario,
                bus,
                speed=args.speed,
                closed_loop=args.closed_loop,
                listener=logger,
                mapping=mapping,
            )
            print(
                f"rig: {scenario.name} on {args.interface} {args.channel}, speed {args.speed:g}x"
                + (", closed loop" if args.closed_loop else ""),
                file=sys.stderr,
                flush=True,
            )
            lag_s = observer_settings(scenario).measurement_lag_s
            print(
                f"rig: its speeds are {1000.0 * lag_s:g} ms older than their frames (half the "
                f"encoders' window): the gateway's loop.measurement_lag_s = {lag_s:g}",
                file=sys.stderr,
                flush=True,
            )
            report = emulator.run(stop)
        finally:
            if logger is not None:
                logger.stop()
    print(report.summary(scenario.name), file=sys.stderr)
    return 0


def _warn_about_rates(scenario: Scenario) -> None:
    """The bus carries each channel at its frame's cycle time; say so where the scenario differs."""
    database = load_database()
    bus_rates = {
        "sensors.wheel_encoder": "RigWheelSpeed12",
        "sensors.reference_encoder": "RigRoller",
        "sensors.torque": "RigMotorTorque12",
        "sensors.pressure": "RigBrake",
        "sensors.force": "RigForceWheel1",
    }
    rates_hz = scenario.settings.sensors.sample_rates_hz()
    for key, frame in bus_rates.items():  # the body's sensors have no frame on the rig's bus
        rate_hz = rates_hz[key]
        cycle_ms = database.get_message_by_name(frame).cycle_time
        if cycle_ms and abs(rate_hz * cycle_ms / 1000.0 - 1.0) > 1e-9:
            print(
                f"rig: note: {scenario.name} samples {key} at {rate_hz:g} Hz; "
                f"the bus carries it at {1000.0 / cycle_ms:g} Hz ({frame})",
                file=sys.stderr,
            )
