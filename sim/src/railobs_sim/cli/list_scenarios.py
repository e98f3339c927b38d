"""List the shipped scenarios.

railobs-sim list
"""

from __future__ import annotations

import argparse

from railobs_sim.scenario import bundled_scenarios


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """No arguments."""


def run(args: argparse.Namespace) -> int:
    for name, path in bundled_scenarios().items():
        print(f"{name:24s} {path}")
    return 0
