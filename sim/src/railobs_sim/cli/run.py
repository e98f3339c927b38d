"""Simulate a scenario and write its run file.

railobs-sim run SCENARIO -o RUN.npz [--plot FIGURE.png] [-q]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from railobs.exit_status import EXIT_BAD_INPUT
from railobs_sim.runner import simulate
from railobs_sim.scenario import load_scenario
from railobs_sim.stepper import SimulationError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario file, or the name of a shipped scenario")
    parser.add_argument("-o", "--output", type=Path, required=True, help="run file to write (.npz)")
    parser.add_argument("--plot", type=Path, help="also draw the run into this figure (.png)")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")


def run(args: argparse.Namespace) -> int:
    from railobs.runfile import save_run

    scenario = load_scenario(args.scenario)
    started = time.perf_counter()
    try:
        simulated_run = simulate(scenario, progress=not args.quiet)
    except SimulationError as error:
        print(f"railobs-sim run: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    elapsed = time.perf_counter() - started
    save_run(simulated_run, args.output)
    if args.plot is not None:
        from railobs_sim.plot import plot_run

        plot_run(simulated_run, args.plot)
    if not args.quiet:
        simulated = float(simulated_run.time_s[-1])
        print(
            f"{scenario.name}: {simulated:.2f} s simulated in {elapsed:.2f} s "
            f"({simulated / elapsed:.0f}x real time), {len(simulated_run.time_s)} samples, "
            f"{len(simulated_run.measurements)} sensor channels -> {args.output}"
            + (f", figure {args.plot}" if args.plot else "")
        )
    return 0
