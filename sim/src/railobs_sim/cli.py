"""``railobs-sim``: run scenarios offline.

    railobs-sim run SCENARIO -o RUN.npz [--plot FIGURE.png]
    railobs-sim check SCENARIO...
    railobs-sim list
    railobs-sim rig SCENARIO [-i socketcan] [-c vcan0] [--speed 1.0] [--closed-loop] [--record LOG]

SCENARIO is a scenario file or the name of a shipped one (``paper1-case1``).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from railobs.config import ConfigError
from railobs_sim import rig_command
from railobs_sim.runner import simulate
from railobs_sim.scenario import bundled_scenarios, load_scenario
from railobs_sim.stepper import SimulationError

EXIT_BAD_INPUT = 2


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="railobs-sim", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)

    run = commands.add_parser("run", help="simulate a scenario and write its run file")
    run.add_argument("scenario", help="scenario file, or the name of a shipped scenario")
    run.add_argument("-o", "--output", type=Path, required=True, help="run file to write (.npz)")
    run.add_argument("--plot", type=Path, help="also draw the run into this figure (.png)")
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")

    check = commands.add_parser("check", help="validate scenario files without running them")
    check.add_argument("scenarios", nargs="+")

    commands.add_parser("list", help="list the shipped scenarios")

    rig = commands.add_parser("rig", help="emulate the rig on a CAN bus, in real time")
    rig_command.add_arguments(rig)

    args = parser.parse_args(argv)
    try:
        if args.command == "run":
            return _run(args.scenario, args.output, args.plot, quiet=args.quiet)
        if args.command == "rig":
            return rig_command.run(args)
        if args.command == "check":
            for name in args.scenarios:
                scenario = load_scenario(name)
                print(f"{scenario.source}: ok ({scenario.plant.name}, {scenario.name})")
            return 0
        for name, path in bundled_scenarios().items():
            print(f"{name:24s} {path}")
        return 0
    except (ConfigError, SimulationError) as error:
        print(f"railobs-sim: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _run(name: str, output: Path, plot: Path | None, *, quiet: bool) -> int:
    from railobs.runfile import save_run

    scenario = load_scenario(name)
    started = time.perf_counter()
    run = simulate(scenario, progress=not quiet)
    elapsed = time.perf_counter() - started
    save_run(run, output)
    if plot is not None:
        from railobs_sim.plot import plot_run

        plot_run(run, plot)
    if not quiet:
        simulated = float(run.time_s[-1])
        print(
            f"{scenario.name}: {simulated:.2f} s simulated in {elapsed:.2f} s "
            f"({simulated / elapsed:.0f}x real time), {len(run.time_s)} samples, "
            f"{len(run.measurements)} sensor channels -> {output}"
            + (f", figure {plot}" if plot else "")
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
