"""List a plant's parameters with where each value comes from (paper or assumption).

    railobs params [PLANT] [--assumed-only]

Prints a Markdown table, so that a user with rig data sees at once which
values are ours to replace.
"""

from __future__ import annotations

import argparse

from railobs.parameters import bundled_path, read_parameter_file
from railobs.plants import PLANTS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("plant", nargs="?", choices=sorted(PLANTS), help="default: every plant")
    parser.add_argument("--assumed-only", action="store_true", help="only the assumed values")


def run(args: argparse.Namespace) -> int:
    for name in [args.plant] if args.plant else list(PLANTS):
        path = bundled_path(PLANTS[name].parameter_file)
        _, provenance = read_parameter_file(path)
        print(f"\n### {name} (`{path.name}`)\n")
        print("| parameter | value | | reason |")
        print("|---|---|---|---|")
        for entry in provenance:
            if args.assumed_only and not entry.assumed:
                continue
            kind = "**assumed**" if entry.assumed else "source"
            print(f"| `{entry.key}` | {entry.value} | {kind} | {entry.reason} |")
    return 0
