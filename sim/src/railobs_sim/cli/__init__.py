"""``railobs-sim``: scenarios offline and the rig emulator, one module a command
(:mod:`railobs.cli.dispatch`).

    railobs-sim run SCENARIO -o RUN.npz [--plot FIGURE.png]
    railobs-sim check SCENARIO...
    railobs-sim list
    railobs-sim rig SCENARIO [-i socketcan] [-c vcan0] [--speed 1.0] [--closed-loop] [--record LOG]
    railobs-sim controller SCENARIO [-i socketcan] [-c vcan0]

SCENARIO is a scenario file or the name of a shipped one (``paper1-case1``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from railobs.cli.dispatch import dispatch

COMMANDS = {
    "run": "railobs_sim.cli.run",
    "check": "railobs_sim.cli.check",
    "list": "railobs_sim.cli.list_scenarios",
    "rig": "railobs_sim.cli.rig",
    "controller": "railobs_sim.cli.controller",
}


def main(argv: Sequence[str] | None = None) -> int:
    description = "Scenarios offline and the rig emulator on a CAN bus."
    return dispatch("railobs-sim", description, COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
