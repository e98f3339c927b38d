"""``railobs``: the offline commands, one module each (:mod:`railobs.cli.dispatch`).

Commands are found through the ``railobs.commands`` entry-point group, so a
distribution that knows more (the simulator, for ``eval``) can add its own
without this library importing it. Each command module provides
``add_arguments(parser)`` and ``run(args) -> int``.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from importlib.metadata import entry_points

from railobs.cli.dispatch import dispatch


def main(argv: Sequence[str] | None = None) -> int:
    commands = {
        entry.name: entry.value
        for entry in sorted(entry_points(group="railobs.commands"), key=lambda e: e.name)
    }
    description = "Running-gear dynamics and wheel-rail adhesion: offline tools."
    return dispatch("railobs", description, commands, argv)


if __name__ == "__main__":
    sys.exit(main())
