"""``railobs brake-test``: a low-adhesion stop once per reference (truth, estimates, fastest axle).

    railobs brake-test SCENARIO [--json] [--plot FILE.png]

``--plot`` draws the three stops side by side, and beside it (``FILE-estimates.png``) every
estimate the observer published in the stop on ``estimates``, as ``railobs eval --plot``.

It prints, per reference, the stopping distance, the adhesion utilisation, the stopping
distance's extension against the truth's, the longest wheel lock, and how often the
reference speed was valid and its largest error (:mod:`railobs_sim.brake_test`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from railobs_sim.brake_test import as_json, brake_test
from railobs_sim.scenario import load_scenario


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="a brake-test scenario file or shipped name")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", type=Path, help="draw the three stops side by side (.png)")


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    results, runs = brake_test(scenario)
    table = as_json(results)
    if args.json:
        print(json.dumps(table))
    else:
        keys = list(next(iter(table.values())))
        print(f"{'':36s}" + "".join(f"{source:>14s}" for source in table))
        for key in keys:
            cells = "".join(
                f"{'-' if row[key] is None else format(row[key], '.4g'):>14s}"
                for row in table.values()
            )
            print(f"{key:36s}{cells}")
    if args.plot is not None:
        from railobs_sim.plot import plot_brake_test, plot_estimates

        plot_brake_test(runs, args.plot, scenario.name)
        estimated = runs["estimates"]
        if estimated.estimates is not None:
            every = args.plot.with_name(f"{args.plot.stem}-estimates{args.plot.suffix}")
            plot_estimates(estimated.run, estimated.estimates, every)
            print(f"railobs brake-test: {args.plot}, and every estimate of the stop on "
                  f"estimates in {every}", file=sys.stderr)  # fmt: skip
    return 0
