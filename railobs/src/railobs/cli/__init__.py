"""``railobs``: the offline commands, one module each (cantools style).

Commands are found through the ``railobs.commands`` entry-point group, so a
distribution that knows more (the simulator, for ``eval``) can add its own
without this library importing it. Each command module provides
``add_arguments(parser)`` and ``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points

from railobs.config import ConfigError

EXIT_BAD_INPUT = 2


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="railobs", description="Running-gear dynamics and wheel-rail adhesion: offline tools."
    )
    commands = parser.add_subparsers(dest="command", required=True)
    modules = {}
    for entry in sorted(entry_points(group="railobs.commands"), key=lambda e: e.name):
        module = importlib.import_module(entry.value)
        modules[entry.name] = module
        sub = commands.add_parser(entry.name, help=(module.__doc__ or "").strip().splitlines()[0])
        module.add_arguments(sub)
    args = parser.parse_args(argv)
    try:
        return int(modules[args.command].run(args))
    except ConfigError as error:
        print(f"railobs {args.command}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
