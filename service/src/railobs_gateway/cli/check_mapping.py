"""Check a mapping file against its DBC; print the resolved table and the bus load.

    railobs-gateway check-mapping [--config gateway.toml] [--mapping MAPPING.toml]

The mapping is the config's (``bus.mapping``) unless ``--mapping`` names one; the bus load of
each plant's cyclic frames is against the config's bit rate. It runs the checks the gateway,
the rig and ``railobs eval`` run (:func:`~railobs.canbus.mapping.load_mapping`,
:func:`~railobs.canbus.gateway_bus.check_gateway_bus`), for every plant the mapping maps, so
what they would refuse it refuses first; what the gateway would run on but not publish fully
is a warning line. Exit status 2 for a mistake or a plant over the 60 % budget.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from railobs.config import ConfigError
from railobs.exit_status import EXIT_BAD_INPUT
from railobs_gateway.config import load_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path)
    parser.add_argument("--mapping", type=Path, help="a mapping file (default: the config's)")


def run(args: argparse.Namespace) -> int:
    from railobs.canbus.busload import DEFAULT_BITRATE_BPS, LOAD_BUDGET
    from railobs.canbus.gateway_bus import check_gateway_bus
    from railobs.canbus.mapping import load_mapping, plant_bus_load, resolved_table

    try:
        config = load_config(args.config)
        path = args.mapping or (Path(config.bus.mapping) if config.bus.mapping else None)
        mapping = load_mapping(path)
        observers = [entry.name for entry in config.observers]
        warnings = [
            warning
            for plant in mapping.plants
            for warning in check_gateway_bus(
                mapping, plant, observers if plant == config.plant.name else ()
            )[1]
        ]
    except (ConfigError, ValueError, OSError) as error:
        print(f"railobs-gateway check-mapping: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print("\n".join(resolved_table(mapping)))
    for warning in dict.fromkeys(warnings):
        print(f"railobs-gateway check-mapping: {mapping.source}: warning: {warning}",
              file=sys.stderr)  # fmt: skip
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
        return EXIT_BAD_INPUT
    return 0
