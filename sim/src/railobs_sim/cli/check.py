"""Validate scenario files without running them.

railobs-sim check SCENARIO...
"""

from __future__ import annotations

import argparse

from railobs_sim.scenario import load_scenario


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenarios", nargs="+", help="scenario files or shipped scenario names")


def run(args: argparse.Namespace) -> int:
    for name in args.scenarios:
        scenario = load_scenario(name)
        print(f"{scenario.source}: ok ({scenario.plant.name}, {scenario.name})")
    return 0
